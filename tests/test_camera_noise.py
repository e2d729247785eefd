"""CameraNoise: white pixel noise of the configured σ, dropped frames at the
configured rate, reproducible per seeded context."""

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.systems.sensors import ImageRgba8U

from tbas_drake.world.camera_noise import AddCameraNoise

RATE_HZ = 10.0


def frames(seed, *, sigma=10.0, drop=0.3, count=60):
    image = ImageRgba8U(32, 32)
    image.mutable_data[:] = 100
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(image)))
    dut = AddCameraNoise(
        builder,
        source.get_output_port(),
        pixel_sigma=sigma,
        drop_probability=drop,
        frame_rate_hz=RATE_HZ,
    )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    dut_context = dut.GetMyContextFromRoot(context)
    out = []
    for k in range(count):
        simulator.AdvanceTo((k + 0.5) / RATE_HZ)
        pixels = np.array(
            dut.GetOutputPort("color_image").Eval(dut_context).data, dtype=float
        )
        dropped = dut.GetOutputPort("frame_dropped").Eval(dut_context)[0]
        out.append((pixels, dropped))
    return out


def test_noise_statistics_and_drop_rate():
    result = frames(1)
    kept = [p for p, d in result if d < 0.5]
    drops = sum(d > 0.5 for _, d in result)
    assert 0.15 < drops / len(result) < 0.45
    noise = np.stack([p[..., :3] for p in kept]) - 100
    assert abs(noise.mean()) < 0.2
    assert abs(noise.std() - 10.0) < 0.5
    assert np.all(np.stack(kept)[..., 3] == 100)  # alpha untouched
    # Independent from frame to frame.
    assert abs(np.corrcoef(noise[0].ravel(), noise[1].ravel())[0, 1]) < 0.05


def test_reproducible_per_seed():
    a, b, c = frames(3, count=5), frames(3, count=5), frames(4, count=5)
    assert all(
        np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a, b)
    )
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c))


def test_no_noise_is_the_ideal_image():
    for pixels, dropped in frames(0, sigma=0.0, drop=0.0, count=3):
        assert dropped == 0.0 and np.all(pixels == 100)
