"""Pydantic models of the public documents.

* :mod:`app.schemas.job`: the job document (input of ``POST /api/v1/jobs`` and ``dlcc solve``),
  with its parts: the robot and actuators (:mod:`app.schemas.robot`), the trajectory
  (:mod:`app.schemas.trajectory`), the weights and controller (:mod:`app.schemas.controller`),
  the payload (:mod:`app.schemas.payload`) and the limits (:mod:`app.schemas.limits`,
  :mod:`app.schemas.load_limits`); the shared field types are in :mod:`app.schemas.fields`, and
  :mod:`app.schemas.validation_errors` turns a document's validation errors into
  ``(field path, reason)`` pairs;
* :mod:`app.schemas.result`: the result document (``GET /api/v1/jobs/{id}/result``), with its
  parts: the verification figures (:mod:`app.schemas.verification`), the gain table
  (:mod:`app.schemas.gains`, also ``GET /api/v1/jobs/{id}/gains``), the time series
  (:mod:`app.schemas.series`) and the robust report (:mod:`app.schemas.robust`);
* :mod:`app.schemas.gateway`: requests and responses of the arm-gateway endpoints.

Everything is re-exported here, so ``from app.schemas import JobDocument`` is the import to use.
"""

from app.schemas.controller import (
    ControllerSpec,
    FeedbackWeights,
    HjbGalerkinController,
    HjbTrackingController,
    OpenLoopController,
    WeightsSpec,
)
from app.schemas.fields import (
    Finite,
    NonNegative,
    Positive,
    StrictInt,
    Vec3,
)
from app.schemas.gains import GainTableDocument, GainTableUnits, SampledLoop
from app.schemas.gateway import (
    DEFAULT_BAUDRATE,
    DeploymentList,
    DeploymentOutcome,
    DeploymentView,
    DeployRequest,
    DeployResult,
    GatewayErrorBody,
    GatewayTarget,
    PortList,
    PortView,
    RunRequest,
)
from app.schemas.job import (
    DiscretizationSpec,
    JobDocument,
    UncertaintySpec,
    VerificationSpec,
)
from app.schemas.payload import (
    BoxShape,
    CylinderShape,
    FixedPayload,
    MaximizePayload,
    PayloadBodySpec,
    PayloadSpec,
    SphereShape,
)
from app.schemas.result import (
    Attempt,
    BindingInterval,
    BindingPoint,
    Bounds,
    Infeasibility,
    JobStatus,
    NominalVerification,
    ResultDocument,
    ResultStatus,
    RobustnessCase,
    Stage,
    Verification,
    is_verified,
    read_summary,
)
from app.schemas.robot import (
    ActuatorSpec,
    JointLimitSpec,
    LibraryRobotSpec,
    LinkSpec,
    PlanarRobotSpec,
    PresetRobotSpec,
    RobotSpec,
    UrdfRobotSpec,
)
from app.schemas.robust import CornerBound, ErrorSeries, RobustReport, RobustScenario
from app.schemas.series import ArmFrames, Series
from app.schemas.trajectory import (
    ExpressionTrajectory,
    HarmonicJoint,
    HarmonicTrajectory,
    PointToPointTrajectory,
    PolynomialTrajectory,
    TrajectorySpec,
    WaypointsTrajectory,
)
from app.schemas.validation_errors import format_validation_errors
from app.schemas.verification import UtilisationRow

__all__ = [
    "ActuatorSpec",
    "BoxShape",
    "CylinderShape",
    "ControllerSpec",
    "DiscretizationSpec",
    "ExpressionTrajectory",
    "FeedbackWeights",
    "Finite",
    "FixedPayload",
    "HarmonicJoint",
    "HarmonicTrajectory",
    "HjbGalerkinController",
    "HjbTrackingController",
    "JobDocument",
    "JointLimitSpec",
    "LibraryRobotSpec",
    "LinkSpec",
    "MaximizePayload",
    "NonNegative",
    "OpenLoopController",
    "PayloadBodySpec",
    "PayloadSpec",
    "PlanarRobotSpec",
    "PointToPointTrajectory",
    "PolynomialTrajectory",
    "Positive",
    "PresetRobotSpec",
    "RobotSpec",
    "SphereShape",
    "StrictInt",
    "TrajectorySpec",
    "UncertaintySpec",
    "UrdfRobotSpec",
    "Vec3",
    "VerificationSpec",
    "WaypointsTrajectory",
    "WeightsSpec",
    "format_validation_errors",
    "Attempt",
    "BindingInterval",
    "BindingPoint",
    "Bounds",
    "Infeasibility",
    "JobStatus",
    "NominalVerification",
    "ResultDocument",
    "ResultStatus",
    "RobustnessCase",
    "Stage",
    "Verification",
    "is_verified",
    "read_summary",
    "UtilisationRow",
    "GainTableDocument",
    "GainTableUnits",
    "SampledLoop",
    "Series",
    "ArmFrames",
    "RobustReport",
    "RobustScenario",
    "CornerBound",
    "ErrorSeries",
    "DEFAULT_BAUDRATE",
    "DeployRequest",
    "DeploymentList",
    "DeploymentOutcome",
    "DeploymentView",
    "DeployResult",
    "GatewayErrorBody",
    "GatewayTarget",
    "PortList",
    "PortView",
    "RunRequest",
]
