"""Camera: round-trip properties, OpenCV as oracle, gradients, dtype and batching, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hypothesis import assume, given
from hypothesis import strategies as st

from avgeom import Camera, image_grid

AV163_CAMERAS = ["cam1", "cam2", "cam3"]


@st.composite
def opencv_cameras_with_rvec(draw) -> tuple[Camera, np.ndarray]:
    """Random OpenCV-style cameras with AV16.3-like or milder distortion, in a random pose.

    Only lenses whose distortion stays one-to-one over the whole image are drawn (a real calibration
    always is): the image corners lie inside the distorted image of the valid radius."""
    w = draw(st.integers(160, 1280))
    h = draw(st.integers(120, 960))
    f = draw(st.floats(0.6, 1.6)) * w
    fy = f * draw(st.floats(0.9, 1.15))
    cx = w / 2 + draw(st.floats(-0.05, 0.05)) * w
    cy = h / 2 + draw(st.floats(-0.05, 0.05)) * h
    K = np.array([[f, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    dist = np.array([draw(st.floats(-0.3, 0.1)), draw(st.floats(-0.05, 0.05)),
                     draw(st.floats(-0.005, 0.005)), draw(st.floats(-0.005, 0.005)), draw(st.floats(-0.01, 0.01))])
    rvec = np.array([draw(st.floats(-np.pi, np.pi)) for _ in range(3)])
    R = cv2.Rodrigues(rvec)[0]
    T = np.array([draw(st.floats(-3, 3)) for _ in range(3)])
    cam = Camera.from_opencv(K, dist, R, T, w, h)
    r = min(cam.valid_radius, 3.0)
    corner = np.hypot(max(cx, w - cx) / f, max(cy, h - cy) / fy)
    assume(corner < 0.9 * r * (1 + dist[0] * r**2 + dist[1] * r**4 + dist[4] * r**6))
    return cam, rvec


def opencv_cameras():
    return opencv_cameras_with_rvec().map(lambda cam_rvec: cam_rvec[0])


def random_pixels(cam: Camera, n: int, seed: int) -> np.ndarray:
    g = np.random.default_rng(seed)
    return np.stack([g.uniform(-0.5, cam.width - 0.5, n), g.uniform(-0.5, cam.height - 0.5, n)], axis=-1)


def image_corners_and_grid(cam: Camera) -> np.ndarray:
    grid = image_grid(cam.width, cam.height, step=2.0).reshape(-1, 2).numpy()
    corners = np.array([[-0.5, -0.5], [cam.width - 0.5, -0.5], [-0.5, cam.height - 0.5],
                        [cam.width - 0.5, cam.height - 0.5]])
    return np.concatenate([grid, corners])


# --- round trips -----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", AV163_CAMERAS)
@given(seed=st.integers(0, 2**31), depth=st.floats(0.3, 10.0))
def test_av163_project_backproject_identity(rig, name, seed, depth):
    cam = rig.cameras[name]
    uv = random_pixels(cam, 256, seed)
    back = cam.project(cam.backproject(uv, np.full(len(uv), depth)))
    assert np.abs(back - uv).max() <= 1e-6


@given(cam=opencv_cameras(), seed=st.integers(0, 2**31), depth=st.floats(0.3, 10.0))
def test_opencv_project_backproject_identity(cam, seed, depth):
    uv = random_pixels(cam, 256, seed)
    X = cam.backproject(uv, np.full(len(uv), depth))
    assert np.abs(cam.project(X) - uv).max() <= 1e-6
    assert np.abs(cam.depth(X) - depth).max() <= 1e-9 * depth


@pytest.mark.parametrize("name", AV163_CAMERAS)
def test_av163_roundtrip_over_whole_image(rig, name):
    """Undistortion converges to ≤ 1e-6 px everywhere in the image, corners included (20 iterations)."""
    cam = rig.cameras[name]
    uv = image_corners_and_grid(cam)
    for depth in (0.3, 2.5, 10.0):
        err = np.abs(cam.project(cam.backproject(uv, np.full(len(uv), depth))) - uv).max()
        assert err <= 1e-6, f"{name} depth {depth}: {err:.2e} px"


@pytest.mark.parametrize("name", AV163_CAMERAS)
@given(seed=st.integers(0, 2**31))
def test_backproject_project_identity_in_front(rig, name, seed):
    cam = rig.cameras[name]
    g = np.random.default_rng(seed)
    uv = random_pixels(cam, 128, seed)
    depth = g.uniform(0.3, 10.0, len(uv))
    X = cam.backproject(uv, depth)  # world points in front of the camera, inside its view
    X2 = cam.backproject(cam.project(X), cam.depth(X))
    assert np.abs(X2 - X).max() <= 1e-8 * max(1.0, np.abs(X).max())
    assert np.abs(cam.depth(X) - depth).max() <= 1e-9


@pytest.mark.parametrize("name", AV163_CAMERAS)
def test_depth_planes_equal_backproject(rig, name):
    cam = rig.cameras[name]
    grid = image_grid(cam.width, cam.height)
    depths = torch.tensor([1.5, 2.0, 4.3], dtype=torch.float64)
    planes = cam.depth_planes(grid, depths)
    assert planes.shape == (3, 96, 120, 3)
    for k, d in enumerate(depths):
        depth = torch.full(grid.shape[:-1], float(d), dtype=torch.float64)
        torch.testing.assert_close(planes[k], cam.backproject(grid, depth))
    torch.testing.assert_close(cam.depth(planes), depths[:, None, None].expand(3, 96, 120))


# --- OpenCV as the oracle --------------------------------------------------------------------------

def _opencv_parts(cam: Camera):
    E = cam.extrinsic.numpy()
    return cam.K.numpy(), cam.dist.numpy(), E[:, :3], E[:, 3]


@pytest.mark.parametrize("name", AV163_CAMERAS)
def test_project_matches_cv2_av163(rig, name):
    cam = rig.cameras[name]
    K, dist, M, t = _opencv_parts(cam)
    X = cam.backproject(random_pixels(cam, 2000, 1), np.random.default_rng(2).uniform(0.3, 10, 2000))
    Xc = X @ M.T + t  # M is a scaled rotation for AV16.3: give OpenCV camera-frame points
    ref, _ = cv2.projectPoints(Xc, np.zeros(3), np.zeros(3), K, dist)
    assert np.abs(cam.project(X) - ref[:, 0]).max() <= 1e-6


@given(cam_rvec=opencv_cameras_with_rvec(), seed=st.integers(0, 2**31))
def test_project_matches_cv2_random(cam_rvec, seed):
    cam, rvec = cam_rvec
    K, dist, _, T = _opencv_parts(cam)
    X = cam.backproject(random_pixels(cam, 500, seed), np.random.default_rng(seed).uniform(0.3, 10, 500))
    ref, _ = cv2.projectPoints(X, rvec, T, K, dist)
    assert np.abs(cam.project(X) - ref[:, 0]).max() <= 1e-6


@pytest.mark.parametrize("name", AV163_CAMERAS)
def test_undistort_matches_cv2(rig, name):
    cam = rig.cameras[name]
    K, dist, _, _ = _opencv_parts(cam)
    uv = image_corners_and_grid(cam)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ref = cv2.undistortPoints(uv[:, None], K, dist, P=K, criteria=criteria)[:, 0]
    X = cam.backproject(uv, np.ones(len(uv)))
    Xc = X @ cam.extrinsic[:, :3].numpy().T + cam.extrinsic[:, 3].numpy()
    undistorted_px = Xc[:, :2] / Xc[:, 2:] @ K[:2, :2].T + K[:2, 2]
    assert np.abs(undistorted_px - ref).max() <= 1e-6


# --- real data ---------------------------------------------------------------------------------------

def _paired_gt(av163_data, seq: str, person: str, cam: str):
    d3 = np.loadtxt(av163_data / "gt" / seq / f"{person}_mouth3d.csv", delimiter=",", skiprows=1)
    d2 = np.loadtxt(av163_data / "gt" / seq / f"{person}_{cam}_mouth2d.csv", delimiter=",", skiprows=1)
    i = np.clip(np.searchsorted(d3[:, 0], d2[:, 1]), 1, len(d3) - 1)
    nearest = np.where(np.abs(d3[i, 0] - d2[:, 1]) < np.abs(d3[i - 1, 0] - d2[:, 1]), i, i - 1)
    ok = np.abs(d3[nearest, 0] - d2[:, 1]) <= 0.02
    return d3[nearest[ok], 1:], d2[ok, 2:] - 1.0  # 1-based corpus pixels -> 0-based


@pytest.mark.parametrize("seq", ["seq24", "seq45"])
@pytest.mark.parametrize("cam_name", AV163_CAMERAS)
def test_av163_mouth_ground_truth_reprojects(rig, av163_data, seq, cam_name):
    """Projecting the corpus 3D mouth GT reproduces its 2D GT (median ≤ 0.35 px pooled, ≤ 1 px each)."""
    cam = rig.cameras[cam_name]
    pooled = []
    persons = sorted(p.name.split("_")[0] for p in (av163_data / "gt" / seq).glob("person*_mouth3d.csv"))
    assert persons, f"no ground truth found for {seq}"
    for person in persons:
        X, uv_gt = _paired_gt(av163_data, seq, person, cam_name)
        keep = rig.in_source_box(torch.as_tensor(X)).numpy() & cam.is_visible(X)
        err = np.linalg.norm(cam.project(X[keep]) - uv_gt[keep], axis=1)
        assert len(err) > 100
        assert np.median(err) <= 1.0, f"{seq} {cam_name} {person}: median {np.median(err):.3f} px"
        pooled.append(err)
    assert np.median(np.concatenate(pooled)) <= 0.35


# --- behaviour: NaN behind, visibility, dtype, batching, numpy/torch ------------------------------

def test_points_behind_camera_give_nan(rig):
    cam = rig.cameras["cam1"]
    X_front = cam.backproject(np.array([[180.0, 140.0]]), np.array([2.0]))
    behind = 2 * cam.center.numpy() - X_front  # mirrored through the optical centre: depth < 0
    assert cam.depth(behind)[0] < 0
    assert np.isnan(cam.project(behind)).all()
    assert not cam.is_visible(behind)[0]
    # on the principal plane (camera-frame z = 0, 0.5 m beside the centre), whatever the rounding of z
    E = cam.extrinsic.numpy()
    on_plane = np.linalg.solve(E[:, :3], np.array([0.5, 0.2, 0.0]) - E[:, 3])[None]
    assert abs(cam.depth(on_plane)[0]) < 1e-12
    assert np.isnan(cam.project(on_plane)).all() and not cam.is_visible(on_plane)[0]


def test_far_off_axis_point_is_not_folded_into_the_image(rig):
    """Beyond the distortion model's valid radius the polynomial folds back; project must say NaN."""
    cam = rig.cameras["cam1"]
    E = cam.extrinsic.numpy()
    Xc = np.array([[2.0 * cam.valid_radius, 0.0, 1.0]])  # way outside the field of view, in front
    X = np.linalg.solve(E[:, :3], (Xc - E[:, 3]).T).T
    assert np.isnan(cam.project(X)).all()
    assert not cam.is_visible(X)[0]


def test_visibility_mask(rig):
    cam = rig.cameras["cam2"]
    uv = np.array([[0.0, 0.0], [359.0, 287.0], [-3.0, 100.0], [100.0, 300.0]])
    X = cam.backproject(np.clip(uv, [-0.5, -0.5], [359.5, 287.5]), np.full(4, 2.0))
    X[2:] = cam.backproject(np.array([[5.0, 100.0], [100.0, 280.0]]), np.full(2, 2.0))
    X[2] += (X[2] - cam.backproject(np.array([[50.0, 100.0]]), np.array([2.0]))[0]) * 0.5  # push left
    X[3] += (X[3] - cam.backproject(np.array([[100.0, 200.0]]), np.array([2.0]))[0]) * 0.5  # push down
    vis = cam.is_visible(X)
    assert vis.tolist() == [True, True, False, False]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtype_and_batching(rig, dtype):
    cam = rig.cameras["cam3"]
    uv = torch.rand(2, 3, 5, 2, dtype=torch.float64) * torch.tensor([359.0, 287.0], dtype=torch.float64)
    depth = 0.5 + 4 * torch.rand(2, 3, 5, dtype=torch.float64)
    X = cam.backproject(uv.to(dtype), depth.to(dtype))
    assert X.shape == (2, 3, 5, 3) and X.dtype == dtype
    assert cam.project(X).shape == (2, 3, 5, 2) and cam.project(X).dtype == dtype
    assert cam.depth(X).shape == (2, 3, 5)
    flat = cam.backproject(uv.reshape(-1, 2), depth.reshape(-1)).reshape(2, 3, 5, 3)
    tol = 1e-4 if dtype == torch.float32 else 1e-12
    torch.testing.assert_close(X.double(), flat, atol=tol, rtol=0)
    assert (cam.project(X).double() - uv).abs().max() <= (2e-3 if dtype == torch.float32 else 1e-6)
    # a scalar depth broadcasts
    assert cam.backproject(uv.to(dtype), torch.tensor(2.0, dtype=dtype)).shape == (2, 3, 5, 3)


def test_numpy_in_numpy_out(rig):
    cam = rig.cameras["cam1"]
    X = cam.backproject(np.array([[10.0, 20.0]]), np.array([2.0]))
    assert isinstance(X, np.ndarray)
    assert isinstance(cam.project(X), np.ndarray)
    assert isinstance(cam.project(torch.as_tensor(X)), torch.Tensor)
    assert isinstance(cam.depth([[0.0, 0.0, 0.5]]), np.ndarray)


# --- gradients --------------------------------------------------------------------------------------

def test_gradcheck_points_pixels_depth(rig):
    cam = rig.cameras["cam1"]
    uv = torch.tensor([[30.0, 40.0], [200.0, 250.0]], dtype=torch.float64, requires_grad=True)
    d = torch.tensor([1.2, 3.4], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(cam.backproject, (uv, d))
    X = cam.backproject(uv, d).detach().requires_grad_(True)
    assert torch.autograd.gradcheck(cam.project, (X,))
    assert torch.autograd.gradcheck(cam.depth, (X,))
    assert torch.autograd.gradcheck(lambda u: cam.depth_planes(u, d), (uv,))


def test_gradcheck_camera_parameters(rig):
    ref = rig.cameras["cam2"]
    k = ref.K
    intrinsics = torch.stack([k[0, 0], k[1, 1], k[0, 2], k[1, 2], k[0, 1]]).requires_grad_(True)
    dist = ref.dist.clone().requires_grad_(True)
    E = ref.extrinsic.clone().requires_grad_(True)
    X = ref.backproject(torch.tensor([[40.0, 50.0], [300.0, 220.0]], dtype=torch.float64),
                        torch.tensor([2.0, 3.0], dtype=torch.float64))
    uv = torch.tensor([[40.0, 50.0], [300.0, 220.0]], dtype=torch.float64)

    def camera(intrinsics, dist, E):  # fx, fy, cx, cy, skew -> K
        fx, fy, cx, cy, s = intrinsics.unbind()
        zero, one = torch.zeros_like(fx), torch.ones_like(fx)
        K = torch.stack([torch.stack([fx, s, cx]), torch.stack([zero, fy, cy]), torch.stack([zero, zero, one])])
        return Camera(K, dist, E, 360, 288)

    def project(*params):
        return camera(*params).project(X)

    def backproject(*params):
        return camera(*params).backproject(uv, torch.tensor([2.0, 3.0], dtype=torch.float64))

    assert torch.autograd.gradcheck(project, (intrinsics, dist, E))
    assert torch.autograd.gradcheck(backproject, (intrinsics, dist, E))


# --- bad input ---------------------------------------------------------------------------------------

def test_bad_input_is_rejected(rig):
    cam = rig.cameras["cam1"]
    with pytest.raises(ValueError, match="depth"):
        cam.backproject(np.array([[10.0, 10.0]]), np.array([0.0]))
    with pytest.raises(ValueError, match="depth"):
        cam.backproject(np.array([[10.0, 10.0]]), np.array([-1.0]))
    with pytest.raises(ValueError, match="uv"):
        cam.backproject(np.array([[np.nan, 10.0]]), np.array([1.0]))
    with pytest.raises(ValueError, match="points"):
        cam.project(np.array([[np.nan, 0.0, 1.0]]))
    with pytest.raises(ValueError, match=r"points: expected shape \(\.\.\., 3\)"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="depths"):
        cam.depth_planes(np.zeros((4, 2)), np.ones((2, 2)))


def test_bad_camera_parameters_are_rejected():
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    with pytest.raises(ValueError, match="dist"):
        Camera.from_opencv(K, [0.1, 0.2, 0.3], np.eye(3), np.zeros(3), 320, 240)
    with pytest.raises(ValueError, match="extrinsic"):
        Camera(K, np.zeros(5), np.zeros((3, 4)), 320, 240)
    with pytest.raises(ValueError, match="K"):
        Camera(np.zeros((3, 3)), np.zeros(5), np.eye(3, 4), 320, 240)
    with pytest.raises(ValueError, match="width"):
        Camera(K, np.zeros(5), np.eye(3, 4), 0, 240)


def test_valid_radius_bounds_monotonic_region():
    cam = Camera.from_opencv(np.diag([300.0, 300.0, 1.0]), [-0.3, 0.0, 0, 0, 0], np.eye(3), [0, 0, 0], 320, 240)
    r = cam.valid_radius
    assert r == pytest.approx(np.sqrt(1 / 0.9))
    no_fold = Camera.from_opencv(np.diag([300.0, 300.0, 1.0]), [0.1, 0.0, 0, 0, 0], np.eye(3), [0, 0, 0], 320, 240)
    assert no_fold.valid_radius == np.inf


def test_shape_errors_name_the_arguments_and_empty_in_gives_empty_out(rig):
    cam = rig.cameras["cam1"]
    with pytest.raises(ValueError, match=r"uv, depth: the depths \(4,\) do not broadcast against .* \(5,\)"):
        cam.backproject(np.zeros((5, 2)), np.ones(4))
    assert cam.backproject(np.zeros((0, 2)), np.ones(0)).shape == (0, 3)
    assert cam.backproject(np.zeros((2, 0, 2)), 1.0).shape == (2, 0, 3)
    assert cam.depth_planes(np.zeros((0, 2)), [1.0, 2.0]).shape == (2, 0, 3)
    assert cam.project(np.zeros((0, 3))).shape == (0, 2) and cam.depth(np.zeros((0, 3))).shape == (0,)
    # a depth per pixel row broadcasts like numpy: (3, 1) against (3, 4)
    X = cam.backproject(np.full((3, 4, 2), 100.0), np.array([[1.0], [2.0], [3.0]]))
    np.testing.assert_allclose(cam.depth(X), np.repeat([[1.0], [2.0], [3.0]], 4, axis=1))


def test_newton_undistortion_against_kornia_fixed_point(rig):
    """The figure in avgeom/camera.py: Newton reaches <= 1e-13 px in 5 steps on every AV16.3 camera (the
    float64 floor), where kornia's fixed-point `undistort_points` leaves > 1e-5 px after 20 iterations in
    cam2's corners; run to 100 iterations, kornia agrees with Newton (an independent check)."""
    from kornia.geometry.calibration import distort_points, undistort_points

    from avgeom.camera import undistort_normalized

    eye = torch.eye(3, dtype=torch.float64)
    worst_kornia_20 = 0.0
    for cam in rig.cameras.values():
        uv = torch.as_tensor(image_corners_and_grid(cam))
        K = cam.K
        y = (uv[:, 1] - K[1, 2]) / K[1, 1]
        xd = torch.stack([(uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0], y], dim=-1)
        scale = torch.stack([K[0, 0], K[1, 1]])

        def residual_px(x, cam=cam, xd=xd, scale=scale):
            return float(((distort_points(x, eye, cam.dist) - xd) * scale).norm(dim=-1).max())

        newton = undistort_normalized(xd, cam.dist, max_steps=5)
        assert residual_px(newton) <= 1e-13
        worst_kornia_20 = max(worst_kornia_20, residual_px(undistort_points(xd[None], eye, cam.dist, num_iters=20)[0]))
        converged = undistort_points(xd[None], eye, cam.dist, num_iters=100)[0]
        assert float(((converged - newton) * scale).norm(dim=-1).max()) <= 1e-11
    assert worst_kornia_20 > 1e-5
