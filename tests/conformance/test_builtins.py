"""The built-in components pass the conformance kit, as a third party's must.

One test per (component, check): every component the registry holds, built with its
defaults, and the configurations whose behaviour the defaults do not reach (a sensor
with a limited range and field of view, so that visibility is exercised; the fixed-horizon
planners with a horizon longer than the steps left; ``continuous`` with an objective
that has no diagonal weights; ``adaptive`` where it always searches deeper). A component
with a required option has no defaults to build it with, and ``waypoints`` built with its
defaults follows the problem's route, which the kit's problems do not have: each is
checked only as configured here, and a test holds that each such component is.
"""

from __future__ import annotations

from activeslam import get_planner, get_sensor_model
from activeslam.registry import Registry, get_plugin_manager
from activeslam.specs import ComponentSpec
from activeslam.testing import parametrize_with_checks

REGISTRY = Registry(get_plugin_manager(autoload=False))

CONFIGURED = [
    get_sensor_model("range_bearing", noise_std=[0.3, 0.02], max_range=8.0, field_of_view=2.0),
    get_planner("receding", horizon=5, objective="logdet"),
    get_planner("hybrid", horizon=1, objective="landmark_max_eig"),
    get_planner("continuous", horizon=2, objective="logdet"),
    get_planner("adaptive", predictor="margin", threshold=1e300, objective="logdet"),  # always deeper
    get_planner("adaptive", keep_plan=True),  # keeps a plan between decisions
    # around the kit's beliefs (robot within a few metres of the origin), so that some are in reach
    get_planner("waypoints", waypoints=[[2.0, 1.0], [-3.0, 4.0], [0.0, -5.0]], reach=3.0, loop=False),
]


NEEDS_A_ROUTE = {"waypoints"}
"""Components whose defaults plan only a problem with a route (a scenario's ``[route]``)."""


def needs_options(spec: ComponentSpec) -> bool:
    """Whether the component cannot be built with its defaults alone (a planner's objective
    the registry fills in), or built so cannot plan the kit's problems."""
    return spec.name in NEEDS_A_ROUTE or any(option.required for option in REGISTRY.options(spec))


def test_every_component_that_needs_options_is_configured():
    """Those left out of the built-with-defaults list below are checked as configured."""
    required = {entry.spec.name for entry in REGISTRY.listing() if needs_options(entry.spec)}
    assert required, "no component needs an option: the filter below is vacuous"
    assert required <= {component.name for component in CONFIGURED}


def test_every_registered_component_is_covered():
    """All four kinds are present, so the parametrisation below is not vacuous."""
    assert {entry.kind for entry in REGISTRY.listing()} == {
        "planner",
        "motion_model",
        "sensor_model",
        "objective",
    }


@parametrize_with_checks(
    [entry.spec for entry in REGISTRY.listing() if not needs_options(entry.spec)] + CONFIGURED
)
def test_built_in_component_passes(component, check):
    check(component)
