"""The passivity layer's state in the loop's declared state (issue 26 item 3): a coupled run with
the layer stopped, its ``state_vector`` set into a fresh loop, continued -- the uninterrupted run's
numbers, on the Python reference and on the compiled loop; without the layer's entries (a fresh
layer) the continuation differs by more than 0.1 N (so the check can fail).

What is not loop state, as in MuJoCo's ``mj_getState``: the sensor's noise generator (moved on
here by the periods run) and the loop closure's warm start (the Newton of the device's closure
starts from where the last loop left it: the first resumed period's wrench differs by rounding,
~1e-15 N, measured; 1e-12 N allowed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from haptic_pin import Mechanism
from haptic_pin.config import load_config
from haptic_pin.simulation import runner
from haptic_pin.simulation.coupled import CoupledLoop, HandReference
from haptic_pin.simulation.kernel_loop import CompiledLoop
from haptic_pin.simulation.loop import build_loop

ROOT = Path(__file__).resolve().parents[1]
# the light grip, where the layer acts (docs/guide/passivity.md); a window, so its rings are state too
LIGHT = ROOT / "docs/bone_passive_light.toml"
PERIODS, STOP = 300, 180


@pytest.fixture(scope="module")
def session():
    mech = Mechanism.default()
    config = load_config(LIGHT).replace({"session": {"duration": PERIODS / 1000.0 + 0.05},
                                         "passivity": {"window": 0.05}})
    setup = runner.coupled_setup(config, mech, "closed")
    start = (setup.trajectory.q[0], setup.trajectory.v[0], setup.trajectory.a[0])
    return runner.resolved_damper(config, mech), mech, start, setup.reference


def _steps(loop, reference, periods):
    out = []
    for k in periods:
        kn = min(k + 1, len(reference[0]) - 1)
        tau, f_user, _, _ = loop.step(HandReference(reference[0][k], reference[0][kn], reference[1][k],
                                                    reference[2][k], reference[2][kn]))
        out.append(np.concatenate((tau, f_user)))
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("backend, cls", [("python", CoupledLoop), ("compiled", CompiledLoop)])
def test_a_loop_with_the_passivity_layer_resumes_from_its_state_vector(backend, cls, session):
    config, mech, start, reference = session

    def loop():
        out = build_loop(config, mech, law="closed", backend=backend, start=start)
        assert type(out) is cls
        return out

    whole = _steps(loop(), reference, range(PERIODS))
    stopped = loop()
    _steps(stopped, reference, range(STOP))
    x = stopped.state_vector()
    layout = stopped.state_layout()
    assert {"passivity_energy", "passivity_tick", "passivity_power_ring"} <= set(layout)
    assert len(x) == sum(layout.values())

    def resumed(x):
        fresh = loop()
        fresh.sensor.white(STOP)  # (the noise generator is not loop state: its stream moved on as the run's)
        fresh.set_state_vector(x)
        np.testing.assert_array_equal(fresh.state_vector(), x)
        return _steps(fresh, reference, range(STOP, PERIODS))

    np.testing.assert_allclose(resumed(x), whole[STOP:], rtol=0, atol=1e-12)
    # the layer's entries replaced by a fresh layer's: the continuation is not the run's
    fresh_layer = loop().controller.passivity.kernel_state(mech.n_ind)
    i = 0
    for name, size in layout.items():
        if name.startswith("passivity_"):
            x[i : i + size] = np.ravel(fresh_layer[name[len("passivity_"):]])
        i += size
    assert np.abs(resumed(x) - whole[STOP:]).max() > 0.1
