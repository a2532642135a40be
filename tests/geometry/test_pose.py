import math

import torch
from kornia.geometry.conversions import euler_from_quaternion, rotation_matrix_to_quaternion

from bevlab.geometry import (
    compose,
    from_euler,
    from_quaternion,
    invert,
    make_pose,
    perturb_pose,
    relative_pose,
    transform_points,
)
from bevlab.geometry.pose import rot_z


def _random_pose(g, n=4):
    q = torch.randn(n, 4, generator=g, dtype=torch.float64)
    return from_quaternion(q, torch.randn(n, 3, generator=g, dtype=torch.float64) * 10)


def test_invert_and_compose():
    g = torch.Generator().manual_seed(0)
    T = _random_pose(g)
    assert torch.allclose(
        compose(T, invert(T)), torch.eye(4, dtype=torch.float64).expand(4, 4, 4), atol=1e-10
    )
    assert torch.allclose(invert(T), torch.linalg.inv(T), atol=1e-10)


def test_relative_pose_of_known_trajectory():
    # ego drives 2 m forward (camera +z) per frame while turning 10 degrees to the left
    T_world = [torch.eye(4, dtype=torch.float64)]
    step = make_pose(
        from_euler(
            torch.tensor(0.0), torch.tensor(math.radians(-10.0)), torch.tensor(0.0)
        ).double(),
        torch.tensor([0.0, 0.0, 2.0], dtype=torch.float64),
    )
    for _ in range(3):
        T_world.append(T_world[-1] @ step)
    T_world = torch.stack(T_world)
    T_ref_tgt = relative_pose(T_world[1], T_world[3])
    assert torch.allclose(T_ref_tgt, step @ step, atol=1e-10)
    # the origin of target 3 is 2 steps ahead in frame 1: a point there maps to T_ref_tgt's translation
    x = transform_points(T_ref_tgt, torch.zeros(1, 3, dtype=torch.float64))
    assert torch.allclose(x[0], (step @ step)[:3, 3])


def test_quaternion_wxyz_order():
    # 90 degrees about z: w = cos(45), z = sin(45)
    q = torch.tensor([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)], dtype=torch.float64)
    T = from_quaternion(q, torch.zeros(3, dtype=torch.float64))
    assert torch.allclose(
        T[:3, :3], rot_z(torch.tensor(math.pi / 2, dtype=torch.float64)), atol=1e-12
    )


def test_euler_agrees_with_kornia():
    roll, pitch, yaw = torch.tensor(0.3), torch.tensor(-0.2), torch.tensor(1.1)
    R = from_euler(roll, pitch, yaw)
    q = rotation_matrix_to_quaternion(R[None])
    r2, p2, y2 = euler_from_quaternion(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    assert torch.allclose(
        torch.stack([r2, p2, y2]).flatten(), torch.stack([roll, pitch, yaw]), atol=1e-5
    )


def test_perturbation_statistics():
    g = torch.Generator().manual_seed(1)
    n = 20000
    T = torch.eye(4, dtype=torch.float64).expand(n, 4, 4)
    Tn = perturb_pose(T, 0.5, (1.0, 2.5, 0.0), generator=g)
    assert abs(Tn[:, :3, 3].std().item() - 0.5) < 0.02
    q = rotation_matrix_to_quaternion(Tn[:, :3, :3].float())
    r, p, y = euler_from_quaternion(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    assert abs(math.degrees(r.std().item()) - 1.0) < 0.05
    assert abs(math.degrees(p.std().item()) - 2.5) < 0.1
    assert math.degrees(y.abs().max().item()) < 1e-3


def test_invert_gradcheck():
    T = _random_pose(torch.Generator().manual_seed(3), 2).requires_grad_()
    assert torch.autograd.gradcheck(invert, (T,))
