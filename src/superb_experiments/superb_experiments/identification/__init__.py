"""Balance identification from recorded campaigns (bags only, no ROS; docs/identification.md).

Modules: ``regressor`` (base reactions linear in 20 inertial parameters, from the
superb_kinematics model), ``estimation`` (weighted least squares, conditioning, what is not
identifiable, uncertainties), ``recommendation`` (counter-mass trims and predicted reactions),
``data`` (a campaign's profile runs through the analysis' bag reading), ``core`` (the whole
identification and its JSON), ``cli`` (``identify``).
"""

from superb_experiments.identification.core import Identification, format_text, identify
from superb_experiments.identification.data import CampaignData, load_campaign, select_runs
from superb_experiments.identification.estimation import Estimate, RunRows, estimate
from superb_experiments.identification.recommendation import (
    CounterMassChange,
    DofRecommendation,
    force_residuals,
    overlay,
    recommend_dof,
)
from superb_experiments.identification.regressor import (
    PARAMETERS,
    counter_mass_change,
    parameter_vector,
    regressor,
)

__all__ = [
    "PARAMETERS",
    "CampaignData",
    "CounterMassChange",
    "DofRecommendation",
    "Estimate",
    "Identification",
    "RunRows",
    "counter_mass_change",
    "estimate",
    "force_residuals",
    "format_text",
    "identify",
    "load_campaign",
    "overlay",
    "parameter_vector",
    "recommend_dof",
    "regressor",
    "select_runs",
]
