import numpy as np
import pytest

from scenegrasp.core.camera import KINECT
from scenegrasp.core.noise import PAPER_GP_SIGMA, gp_noise, paper_noise
from scenegrasp.sim.sensor import kinect_depth


def test_paper_gamma_has_the_papers_moments(rng):
    flat = np.ones((4, 4), np.float32)
    alphas = np.array([paper_noise(flat, np.random.default_rng(s), gp_sigma=0.0)[0, 0] for s in range(3000)])
    assert alphas.mean() == pytest.approx(1.0, abs=0.002)  # k * scale = 5000 * 0.0002
    assert alphas.std() == pytest.approx(np.sqrt(5000) * 0.0002, rel=0.08)


def test_gp_noise_is_smooth_with_the_stated_sigma(rng):
    noise = gp_noise((480, 640), PAPER_GP_SIGMA, 6, rng)
    assert noise.shape == (480, 640)
    assert abs(noise.mean()) < 1e-4
    assert 0.6 * PAPER_GP_SIGMA < noise.std() < 1.1 * PAPER_GP_SIGMA
    lag = lambda k: np.corrcoef(noise[:, :-k].ravel(), noise[:, k:].ravel())[0, 1]  # noqa: E731
    assert lag(1) > 0.9  # correlated within the 6 px bandwidth
    assert abs(lag(30)) < 0.1  # independent far beyond it


def test_paper_noise_is_seeded_and_keeps_holes():
    depth = np.full((60, 80), 0.7, np.float32)
    depth[10:20, 10:20] = 0
    a = paper_noise(depth, np.random.default_rng(5))
    assert np.array_equal(a, paper_noise(depth, np.random.default_rng(5)))
    assert np.all(a[10:20, 10:20] == 0)


def test_kinect_model_axial_noise_quantisation_and_shadows():
    depth = np.full((480, 640), 1.0, np.float32)
    depth[:, :320] = 0.9  # a near surface on the left: the far side right of its edge is in the projector's shadow
    out = kinect_depth(depth, KINECT, np.random.default_rng(1))
    far = out[50:430, 340:620]
    far = far[far > 0]
    assert 0.0015 < far.std() < 0.004  # Nguyen et al. at 1 m (1.9 mm) plus 1/8 px disparity steps
    assert len(np.unique(np.round(far, 5))) < 15  # quantised, not continuous
    assert (out[:, 321:323] == 0).mean() > 0.8  # the shadowed band
    assert (out[:, 340:620] == 0).mean() < 0.02  # away from edges only random dropout
    u = np.arange(640)
    grazing = np.tile(np.exp(0.012 * (u - 270)).astype(np.float32), (480, 1))  # a surface seen at about 82 deg
    assert (kinect_depth(grazing, KINECT, np.random.default_rng(1))[:, 280:360] == 0).mean() > 0.9


def test_d435_model_noise_grows_with_the_square_of_distance_and_drops_edges():
    from scenegrasp.core.camera import D435
    from scenegrasp.sim.sensor import D435_RANGE, d435_depth

    depth = np.full((480, 848), 0.5, np.float32)
    depth[:, 424:] = 1.0  # a step: near on the left, far on the right
    depth[:40, :40] = 0.2  # closer than the D435's minimum range
    out = d435_depth(depth, D435, np.random.default_rng(3))
    near, far = out[60:420, 60:380], out[60:420, 460:800]
    near, far = near[near > 0], far[far > 0]
    assert far.std() / near.std() == pytest.approx(4.0, rel=0.25)  # (1.0 / 0.5)^2
    assert 0.002 < far.std() < 0.005 and np.allclose(far * 1000, np.round(far * 1000), atol=1e-3)  # mm steps
    assert 0.3 < (out[100:400, 422:427] == 0).mean() < 0.7  # about half the pixels along the step dropped
    assert (out[60:420, 460:800] == 0).mean() < 0.02  # away from edges only the random dropout
    assert np.all(out[:38, :38] == 0) and D435_RANGE[0] > 0.2
