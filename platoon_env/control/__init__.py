"""Control layer: follower spacing control (topologies, spacing policies, V2V channel,
the scalable adaptive law and baselines) and single-vehicle speed loops."""

# the control kernels inline the dynamics' helpers: the dynamics package's cache guard must run
# before any of them is loaded from numba's cache
from .. import dynamics as _dynamics  # noqa: F401

# --- follower spacing control (topology, policy, communication, adaptive law, baselines)
from .adaptive_law import MULTIBODY_LAW_PARAMS, AdaptiveLawParams, AdaptiveSpacingLaw
from .baselines import ACC, PathCACC, PathCACCParams, PloegCACC
from .communication import ACC as ACC_FIELD
from .communication import (
    N_FIELDS,
    POS,
    VEL,
    ChannelOutput,
    CommunicationChannel,
    Received,
    platoon_links,
)
from .spacing_policy import (
    CAR_SPACING_M,
    TRAIN_CARRIAGE_SPACING_M,
    ConstantSpacing,
    ConstantTimeHeadway,
    SpacingPolicy,
)
from .topology import TOPOLOGY_NAMES, Topology, follower_name

__all__ = [
    "ACC",
    "ACC_FIELD",
    "CAR_SPACING_M",
    "MULTIBODY_LAW_PARAMS",
    "N_FIELDS",
    "POS",
    "TOPOLOGY_NAMES",
    "TRAIN_CARRIAGE_SPACING_M",
    "VEL",
    "AdaptiveLawParams",
    "AdaptiveSpacingLaw",
    "ChannelOutput",
    "CommunicationChannel",
    "ConstantSpacing",
    "ConstantTimeHeadway",
    "PathCACC",
    "PathCACCParams",
    "PloegCACC",
    "Received",
    "SpacingPolicy",
    "Topology",
    "follower_name",
    "platoon_links",
]
