"""The record stream: appended blocks read back whole, at every flush, with the failure record."""

import numpy as np
import pytest

from platoon_env.io.stream import RecordStream, read_record_stream


def _block(k0, n, shape=(2, 3), n_ch=2):
    t = (k0 + 1 + np.arange(n)) * 0.01
    data = np.random.default_rng(k0).normal(size=shape + (n, n_ch))
    return t, data


def test_stream_reads_back_every_appended_block_in_order(tmp_path):
    path = tmp_path / "s.h5"
    stream = RecordStream(path, ("x_m", "v_mps"), (2, 3), {"kind": "car"}, flush_interval_s=0.0)
    blocks = [_block(0, 3), _block(3, 0), _block(3, 2)]  # an empty block: a call between two records
    for i, (t, d) in enumerate(blocks):
        stream.append(t, d)
        # flushed after every append: the file on disk holds everything so far
        time_s, ch, meta, failure = read_record_stream(path)
        n = sum(b[0].size for b in blocks[: i + 1])
        assert time_s.size == n and ch["x_m"].shape == (2, 3, n)
    expected = np.concatenate([d for _, d in blocks], axis=2)
    assert np.array_equal(ch["x_m"], expected[..., 0]) and np.array_equal(ch["v_mps"], expected[..., 1])
    assert np.allclose(time_s, 0.01 * np.arange(1, 6)) and meta == {"kind": "car"} and failure is None


def test_stream_holds_blocks_until_the_interval_and_writes_them_with_the_failure(tmp_path):
    path = tmp_path / "s.h5"
    stream = RecordStream(path, ("x_m", "v_mps"), (2, 3), {}, flush_interval_s=3600.0)
    stream.append(*_block(0, 4))
    assert read_record_stream(path)[0].size == 0  # created empty and readable, the block still queued
    stream.flush(failure={"message": "rank 1 died", "time_s": 0.04})
    time_s, ch, _, failure = read_record_stream(path)
    assert time_s.size == 4 and failure == {"message": "rank 1 died", "time_s": 0.04}


def test_stream_rejects_a_block_of_another_shape(tmp_path):
    stream = RecordStream(tmp_path / "s.h5", ("x_m", "v_mps"), (2, 3), {})
    with pytest.raises(ValueError, match=r"record block of shape \(2, 4, 1, 2\) does not fit"):
        stream.append(*_block(0, 1, shape=(2, 4)))
    with pytest.raises(FileNotFoundError, match="no record stream at"):
        read_record_stream(tmp_path / "missing.h5")
