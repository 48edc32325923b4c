"""Which belief update the actor (and the helper's VOA) uses: the paper's or a calibrated one.

The object parameter files of the launch files give ``update_function: auto``: the artifact's
calibrated likelihood for its sensor when ``voa calibrate`` has stored one (``lidar_beam_model``
or ``depth_pixel_model``), otherwise the paper's function the project has always defaulted to
(tau2 ``lidar_exp_norm`` for the lidar, tau5 ``depth_iou`` for the depth camera). Any stored
name stays selectable explicitly (``update_function: lidar_exp_norm``), and ``""`` keeps its
old meaning (the artifact's first similarity by name).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "AUTO",
    "CALIBRATED_UPDATE_FUNCTION",
    "PAPER_UPDATE_FUNCTION",
    "resolve_update_function",
]

#: The parameter value that picks the calibrated likelihood when the artifact holds one.
AUTO = "auto"

#: The paper's update function the project defaults to, per sensor.
PAPER_UPDATE_FUNCTION = {"lidar": "lidar_exp_norm", "depth": "depth_iou"}

#: The calibrated likelihood of each sensor (:mod:`voa_core.likelihood_fit`).
CALIBRATED_UPDATE_FUNCTION = {"lidar": "lidar_beam_model", "depth": "depth_pixel_model"}


def resolve_update_function(model: Any, requested: str) -> str:
    """The update function's name for ``model`` (an :class:`~voa_core.artifact.ObjectModel`).

    Parameters
    ----------
    requested : str
        ``"auto"`` (calibrated if stored, else the paper's default), ``""`` (the first stored
        similarity by name), or a name the artifact must hold.

    Raises
    ------
    ValueError
        A name the artifact does not hold (the message lists what it holds), or ``auto`` for
        an artifact holding neither the calibrated nor the paper's default function.
    """
    held = sorted(model.similarity)
    if requested == AUTO:
        for name in (
            CALIBRATED_UPDATE_FUNCTION.get(model.sensor_type, ""),
            PAPER_UPDATE_FUNCTION.get(model.sensor_type, ""),
        ):
            if name in model.similarity:
                return name
        raise ValueError(
            f"update_function auto: the {model.sensor_type} artifact holds neither "
            f"{CALIBRATED_UPDATE_FUNCTION.get(model.sensor_type)!r} nor "
            f"{PAPER_UPDATE_FUNCTION.get(model.sensor_type)!r} (has {held})"
        )
    if requested == "":
        if not held:
            raise ValueError("the artifact holds no similarity")
        return held[0]
    if requested not in model.similarity:
        raise ValueError(f"update_function {requested!r} not in the artifact (has {held})")
    return requested
