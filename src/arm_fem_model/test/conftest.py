"""Fixtures of arm_fem_model's tests: the arm, the reference engines and the test states."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from arm_description.params import ArmParams, load_arm
from arm_description.trajectory import Trajectory, plan_paper_move
from arm_description.urdf import generate_urdf


@pytest.fixture(scope="session")
def arm() -> ArmParams:
    """Return the shipped arm."""
    return load_arm()


@pytest.fixture(scope="session")
def paper_move(arm: ArmParams) -> Trajectory:
    """Return the paper's 81-sample move (arm_description.trajectory)."""
    return plan_paper_move(arm)


@pytest.fixture(scope="session")
def pin_model(arm: ArmParams) -> tuple[Any, Any]:
    """Pinocchio model + data of the URDF with gravity (0, -g, 0)."""
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromXML(generate_urdf(arm))
    model.gravity.linear[:] = (0.0, -arm.gravity, 0.0)
    return model, model.createData()


@pytest.fixture(scope="session")
def mj_model(arm: ArmParams) -> tuple[Any, Any]:
    """Return MuJoCo model + data of the URDF: gravity (0, -g, 0), no armature/damping, constraints off."""
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjModel.from_xml_string(generate_urdf(arm))
    m.opt.gravity[:] = (0.0, -arm.gravity, 0.0)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    assert np.all(m.dof_armature == 0.0) and np.all(m.dof_damping == 0.0)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
    assert names == list(arm.joint_names)
    return m, mujoco.MjData(m)


@pytest.fixture(scope="session")
def random_states(arm: ArmParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """300 random spatial states within the joint limits, |θ̇1| >= 0.3 rad/s (slewing and pitching)."""
    rng = np.random.default_rng(20180215)
    n = 300
    lo = np.array([lim.lower for lim in arm.limits])
    hi = np.array([lim.upper for lim in arm.limits])
    q = rng.uniform(lo, hi, size=(n, 4))
    qd = rng.uniform(-2.0, 2.0, size=(n, 4))
    qd[:, 0] = np.sign(rng.uniform(-1, 1, n)) * rng.uniform(0.3, 2.0, n)
    qdd = rng.uniform(-5.0, 5.0, size=(n, 4))
    return q, qd, qdd
