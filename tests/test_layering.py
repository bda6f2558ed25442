"""Layering you can read (issue 26 item 7): the package's import graph, read from its source."""

import pytest
from layering import read_graph


@pytest.fixture(scope="module")
def graph():
    return read_graph()


def test_the_graph_reader_sees_relative_and_local_imports(graph):
    # a known top-level arrow, a known function-local one, and a re-export left out
    assert "haptic_pin.rotations" in graph.top["haptic_pin.taskspace"]
    assert "haptic_pin.path" in graph.top["haptic_pin.session"]
    assert ("haptic_pin.simulation.runner", "haptic_pin.stability.damper") in {(m, t) for m, t, _ in graph.local}
    assert not graph.graph().has_edge("haptic_pin.stability", "haptic_pin.stability.predictive")


def test_the_model_kinematics_and_environment_floors_have_no_import_circle(graph):
    """Rotations (haptic_pin.rotations) under the task space and the kinematics, the urethra's
    geometry (haptic_pin.path) under the session and the environment: no circle among them, the
    function-local imports counted."""
    circles = graph.circles()
    floors = {"haptic_pin.model", "haptic_pin.kinematics", "haptic_pin.taskspace", "haptic_pin.sidecar",
              "haptic_pin.dynamics", "haptic_pin.environment", "haptic_pin.session", "haptic_pin.path",
              "haptic_pin.rotations", "haptic_pin.mechanism"}
    assert not [c for c in circles if floors & set(c)], circles


def test_no_import_circle_at_all(graph):
    """No circle anywhere: the states below the kinematics and the dynamics, the coupled hand in the
    simulation (not in the hand data), the session a config asks for below the runner and the
    analysis, the Z-width above the linearisation and the 1-dof reduction, the view above the
    mechanism."""
    assert graph.circles() == []


def test_the_flat_api_resolves_to_each_names_home():
    """``haptic_pin.<name>`` for every name of ``__all__``, loaded on first use, is the object of
    the module that defines it."""
    import importlib

    import haptic_pin

    for name in haptic_pin.__all__:
        value = getattr(haptic_pin, name)
        if name in haptic_pin._LAZY:
            home = importlib.import_module(f"haptic_pin.{haptic_pin._LAZY[name]}")
            assert getattr(home, name) is value, name
    for name in ("simulate", "predict", "tune", "identify", "run_sweep", "Mechanism", "SimulationConfig"):
        assert name in haptic_pin.__all__
