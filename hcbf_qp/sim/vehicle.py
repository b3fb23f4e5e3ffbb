r"""The vehicles the pilot experiment runs on, by name, and what the loop needs of a plant.

``"single_integrator"`` (the default) is the paper's :math:`\dot x_a = u_a`: the loop
(:mod:`hcbf_qp.sim.loop`) integrates it itself, bit for bit as before this module existed.
``"rov"`` is the planar BlueROV2 Heavy of :func:`hcbf_qp.vehicles.rov_2d` (mass, added mass,
linear and quadratic drag, thrust limits): its plant, F-AC, stick mapping and controllers are in
:mod:`hcbf_qp.sim.vehicle_rov`, and the loop steps it through the plant hook
(``PilotStep(..., plant=...)``).

A plant is any object with

* ``n`` (the state's length; the first two entries are the position :math:`x_a`, m) and
  ``initial_state(x0, y0) -> list`` (at rest at a point);
* ``advance(state, u0, u1, dt) -> list``: the state one control step later with the input
  held over the step (a zero-order hold, as a digital controller applies it).

A plant's controller has the loop controller's ``step`` with the *whole state* in place of
the position and returns the plant's input (e.g. thrust), the law's correction in the same
units and, after ``active, beta, beta_dot``, the nominal input (two more floats).
"""

from __future__ import annotations

from typing import Any, Protocol

from .._validate import check_choice
from ..errors import InvalidInputError

__all__ = ["VEHICLES", "Plant", "check_pilot_options", "check_vehicle", "default_backend", "pilot_controller",
           "pilot_run", "pilot_scenario"]

VEHICLES: tuple[str, ...] = ("single_integrator", "rov")
"""The vehicles ``hcbf-qp reproduce --vehicle`` and ``compare-formulations --vehicle`` take."""


class Plant(Protocol):
    """What :class:`~hcbf_qp.sim.loop.PilotStep` needs of a plant (module docstring)."""

    n: int

    def initial_state(self, x0: float, y0: float) -> list[float]:
        """The state at rest at ``(x0, y0)`` (m).

        Parameters
        ----------
        x0, y0 : float
            Position (m).
        """
        ...

    def advance(self, state: list[float], u0: float, u1: float, dt: float) -> list[float]:
        """The state ``dt`` later with the input ``(u0, u1)`` held.

        Parameters
        ----------
        state : list of float
            The state now.
        u0, u1 : float
            The input, held over the step.
        dt : float
            Control step (s).
        """
        ...


def check_vehicle(vehicle: Any) -> str:
    """``vehicle`` if it is one of :data:`VEHICLES`, else a typed error naming them.

    Parameters
    ----------
    vehicle : str
        A vehicle name.

    Raises
    ------
    UnknownNameError
        Not one of :data:`VEHICLES`.
    """
    return check_choice("vehicle", vehicle, VEHICLES)


def default_backend(vehicle: str) -> str:
    """The region law's backend a vehicle's runs use unless told.

    The closed form for the single integrator's circle, ``casadi_daqp`` on the ROV (its thrust
    limits need a QP).

    Parameters
    ----------
    vehicle : str
        One of :data:`VEHICLES`.
    """
    return "closed_form" if check_vehicle(vehicle) == "single_integrator" else "casadi_daqp"


def check_pilot_options(vehicle: str, formulation: str, backend: str) -> None:
    """Refuse, before any run, a formulation or backend the vehicle's pilot runs cannot use.

    Parameters
    ----------
    vehicle : str
        Not ``"single_integrator"`` (whose laws :func:`~hcbf_qp.sim.region_law.make_region_law`
        checks).
    formulation, backend : str
        The region construction (:data:`~hcbf_qp.sim.vehicle_rov.ROV_FORMULATIONS`) and its
        shield's backend (a QP backend: the thrust limits rule out the closed form).

    Raises
    ------
    UnknownNameError
        An unknown vehicle, construction or backend.
    """
    from ..solvers import REGISTRY
    from .vehicle_rov import ROV_FORMULATIONS

    check_vehicle(vehicle)
    check_choice("formulation", formulation, ROV_FORMULATIONS)
    check_choice("backend", backend, ["auto", *(s.name for s in REGISTRY if s.name != "closed_form")])


def pilot_run(
    vehicle: str,
    controller: str,
    operator: Any,
    seed: Any,
    *,
    formulation: str = "circle",
    backend: str = "casadi_daqp",
    rate_limit: str = "derived",
    eps: float = 0.1,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[Any, Any]:
    """One pilot run on a vehicle with dynamics: ``(SimLog, region law or None)``.

    Parameters
    ----------
    vehicle : str
        ``"rov"``.
    controller : {"proposed", "simple_hsc", "automation"}
    operator : SimulatedOperator or ScriptedOperator
    seed : int or numpy.random.SeedSequence
        The run's noise seed (:func:`~hcbf_qp.sim.loop.simulate`).
    formulation, backend, rate_limit, eps
        The proposed method's (:func:`~hcbf_qp.sim.vehicle_rov.make_rov_controller`).
    origin : (float, float)
        Start of the path (m).
    """
    from .loop import simulate

    ctrl = pilot_controller(
        vehicle, controller, formulation=formulation, backend=backend, rate_limit=rate_limit, eps=eps
    )
    log = simulate(operator, ctrl, scenario=pilot_scenario(vehicle, origin), seed=seed, plant=ctrl.plant)
    log.meta["vehicle"] = vehicle
    return log, getattr(ctrl, "law", None)


def pilot_controller(
    vehicle: str,
    controller: str = "proposed",
    *,
    formulation: str = "circle",
    backend: str = "casadi_daqp",
    rate_limit: str = "derived",
    eps: float = 0.1,
) -> Any:
    """A controller for a vehicle with dynamics (its ``plant`` and, if it has a region, ``law``).

    Parameters
    ----------
    vehicle : str
        ``"rov"``.
    controller : {"proposed", "simple_hsc", "automation"}
    formulation, backend, rate_limit, eps
        As :func:`~hcbf_qp.sim.vehicle_rov.make_rov_controller`.
    """
    from .vehicle_rov import make_rov_controller

    if check_vehicle(vehicle) == "single_integrator":
        raise InvalidInputError("vehicle", vehicle, "a vehicle with dynamics (see sim.controllers)")
    return make_rov_controller(
        controller, formulation=formulation, backend=backend, rate_limit=rate_limit, eps=eps
    )


def pilot_scenario(vehicle: str, origin: tuple[float, float] = (0.0, 0.0)) -> Any:
    """The pilot task for a vehicle (the ROV's is time-scaled: :func:`~hcbf_qp.sim.vehicle_rov.rov_scenario`).

    Parameters
    ----------
    vehicle : str
        One of :data:`VEHICLES`.
    origin : (float, float)
        Start of the path (m).
    """
    from .scenario import default_scenario
    from .vehicle_rov import rov_scenario

    if check_vehicle(vehicle) == "single_integrator":
        return default_scenario(origin=origin)
    return rov_scenario(origin=origin)
