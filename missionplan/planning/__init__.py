"""Stage 6, the plan: the whole planning run below the command line, and output folders.

:func:`plan` runs every stage and returns a typed, frozen :class:`Plan`;
:func:`check` runs the geometry stages and predicts the sorties;
:func:`load_plan` is the one reader of an output folder; :meth:`Plan.save`,
:meth:`Plan.missions` and :func:`validate_mission_file` do the rest of the job
(the pictures are :mod:`missionplan.report`'s, which reads plans through :func:`load_plan`).
"""

from missionplan._lazy import lazy_exports

__all__ = ["plan", "check", "load_plan", "export_missions", "validate_mission_file", "Plan",
           "PlanPoses", "PlanSortie", "PlanSummary", "Lengths", "CoverageResult", "FaceCounts", "Scene",
           "CheckReport", "SortiePrediction"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "export_missions": "missionplan.planning.outputs",
    "load_plan": "missionplan.planning.outputs",
    "CoverageResult": "missionplan.planning.result",
    "FaceCounts": "missionplan.planning.result",
    "Lengths": "missionplan.planning.result",
    "Plan": "missionplan.planning.result",
    "PlanPoses": "missionplan.planning.result",
    "PlanSortie": "missionplan.planning.result",
    "PlanSummary": "missionplan.planning.result",
    "Scene": "missionplan.planning.result",
    "CheckReport": "missionplan.planning.run",
    "SortiePrediction": "missionplan.planning.run",
    "check": "missionplan.planning.run",
    "plan": "missionplan.planning.run",
    "validate_mission_file": "missionplan.planning.validation",
}, globals())
