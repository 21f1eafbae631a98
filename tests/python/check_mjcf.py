#!/usr/bin/env python3
"""Checks an exported MJCF hand against our own forward solve.

Usage: check_mjcf.py MODEL.xml EXPECTED.json

EXPECTED.json (written by tests/mjcf_mujoco.rs) holds the joint and tendon names, the joint
limits, a few poses (radians) and, at each, our tendon lengths and moment arms (mm). This loads
the model with MuJoCo, sets each pose by joint name, runs the position stage and compares
MuJoCo's tendon lengths (plus the model's `TENDON.length_offset` numeric) and -ten_J with ours.

Exit codes: 0 all agree, 1 a mismatch (report on stderr), 2 bad input, 3 mujoco or numpy
missing (the caller decides whether that is a failure).
"""

import json
import sys

try:
    import numpy as np
    import mujoco
except ImportError as e:  # the Rust test turns this into a skip or, under CI, a failure
    print(f"check_mjcf: cannot import mujoco/numpy: {e}", file=sys.stderr)
    sys.exit(3)


def dense_tendon_jacobian(model, data):
    """ten_J as a (ntendon, nv) array, whether MuJoCo stores it dense or sparse."""
    nt, nv = model.ntendon, model.nv
    flat = np.asarray(data.ten_J).ravel()
    # Newer MuJoCo keeps ten_J sparse, its structure in the model.
    if hasattr(model, "ten_J_rownnz"):
        dense = np.zeros((nt, nv))
        for t in range(nt):
            adr, nnz = int(model.ten_J_rowadr[t]), int(model.ten_J_rownnz[t])
            for k in range(adr, adr + nnz):
                dense[t, int(model.ten_J_colind[k])] = flat[k]
        return dense
    return flat.reshape(nt, nv)


def model_id(model, obj, kind, name, problems):
    """The id of the `kind` called `name`, or -1 with the problem noted."""
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        problems.append(f"{kind} `{name}` is not in the model")
    return i


def joint_id(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


def check_keyframes(model, data, exp):
    """Every named pose is a keyframe with the same angle at every joint (MJCF's joint order
    is the body tree's, not the hand file's)."""
    problems = []
    for key in exp["keyframes"]:
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, key["name"])
        if kid < 0:
            problems.append(f"no keyframe `{key['name']}`")
            continue
        mujoco.mj_resetDataKeyframe(model, data, kid)
        for name, q in zip(exp["joints"], key["q_rad"]):
            got = data.qpos[model.jnt_qposadr[joint_id(model, name)]]
            if abs(got - q) > 1e-12:
                problems.append(f"keyframe `{key['name']}`: joint `{name}` {got}, ours {q}")
    return problems


def check_couplings(model, exp):
    """Every coupling is a joint equality follower = ratio * leader."""
    problems = []
    for follower, leader, ratio in exp["couplings"]:
        f, l = joint_id(model, follower), joint_id(model, leader)
        found = [
            e
            for e in range(model.neq)
            if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj1id[e] == f and model.eq_obj2id[e] == l
        ]
        if not found:
            problems.append(f"no joint equality `{follower}` = f(`{leader}`)")
            continue
        coef = list(model.eq_data[found[0]][:5])
        want = [0.0, ratio, 0.0, 0.0, 0.0]
        if max(abs(a - b) for a, b in zip(coef, want)) > 1e-12:
            problems.append(f"equality `{follower}`: polycoef {coef}, want {want}")
    return problems


def check_simulation(model, data, exp):
    """The model simulates: every tendon pulling at a quarter of its maximum for 2 s keeps the
    state finite, the joints within their limits and the couplings held (0.5 degree)."""
    problems = []
    mujoco.mj_resetData(model, data)
    data.ctrl[:] = 0.25 * model.actuator_ctrlrange[:, 0]
    for _ in range(int(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    if not np.all(np.isfinite(data.qpos)):
        return ["simulation: the state is not finite after 2 s"]
    tol = np.radians(0.5)
    for j, name in enumerate(exp["joints"]):
        q = data.qpos[model.jnt_qposadr[joint_id(model, name)]]
        lo, hi = exp["limits_rad"][j]
        if q < lo - tol or q > hi + tol:
            problems.append(f"simulation: joint `{name}` at {np.degrees(q):.3f} deg, limits [{np.degrees(lo):.3f}, {np.degrees(hi):.3f}]")
    for follower, leader, ratio in exp["couplings"]:
        qf = data.qpos[model.jnt_qposadr[joint_id(model, follower)]]
        ql = data.qpos[model.jnt_qposadr[joint_id(model, leader)]]
        if abs(qf - ratio * ql) > tol:
            problems.append(f"simulation: coupling `{follower}` = {ratio} `{leader}` off by {np.degrees(qf - ratio * ql):.3f} deg")
    return problems


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    xml_path, expected_path = argv[1], argv[2]
    with open(expected_path) as f:
        exp = json.load(f)
    model = mujoco.MjModel.from_xml_path(xml_path)
    data = mujoco.MjData(model)
    unit_mm = float(exp["model_unit_mm"])
    problems = []

    joint_ids = [model_id(model, mujoco.mjtObj.mjOBJ_JOINT, "joint", n, problems) for n in exp["joints"]]
    tendon_ids = []
    offsets = []
    for name in exp["tendons"]:
        tendon_ids.append(model_id(model, mujoco.mjtObj.mjOBJ_TENDON, "tendon", name, problems))
        try:
            offsets.append(float(model.numeric(f"{name}.length_offset").data[0]))
        except KeyError:
            problems.append(f"numeric `{name}.length_offset` is not in the model")
            offsets.append(0.0)
    if problems:
        for p in problems:
            print(f"check_mjcf: {exp['hand']}: {p}", file=sys.stderr)
        return 1

    for j, (name, jid) in enumerate(zip(exp["joints"], joint_ids)):
        lo, hi = exp["limits_rad"][j]
        if not model.jnt_limited[jid] or abs(model.jnt_range[jid][0] - lo) > 1e-12 or abs(model.jnt_range[jid][1] - hi) > 1e-12:
            problems.append(
                f"joint `{name}`: MuJoCo range {list(model.jnt_range[jid])} limited={model.jnt_limited[jid]}, ours [{lo}, {hi}]"
            )

    tol_len = exp["tolerance_length_mm"]
    tol_arm = exp["tolerance_arm_mm"]
    worst_len = (0.0, None)
    worst_arm = (0.0, None)
    for pi, pose in enumerate(exp["poses"]):
        mujoco.mj_resetData(model, data)
        for jid, q in zip(joint_ids, pose["q_rad"]):
            data.qpos[model.jnt_qposadr[jid]] = q
        mujoco.mj_fwdPosition(model, data)
        jac = dense_tendon_jacobian(model, data)
        for t, (name, tid) in enumerate(zip(exp["tendons"], tendon_ids)):
            ours = pose["lengths_mm"][t]
            theirs = (data.ten_length[tid] + offsets[t]) * unit_mm
            diff = abs(theirs - ours)
            if diff > worst_len[0]:
                worst_len = (diff, (pi, name))
            if diff > tol_len[t]:
                problems.append(
                    f"pose {pi}: tendon `{name}` length: MuJoCo {theirs:.9f} mm, ours {ours:.9f} mm (diff {diff:.3e} > {tol_len[t]:.1e})"
                )
            for j, (jname, jid) in enumerate(zip(exp["joints"], joint_ids)):
                ours_arm = pose["arms_mm"][t][j]
                theirs_arm = -jac[tid, model.jnt_dofadr[jid]] * unit_mm
                d = abs(theirs_arm - ours_arm)
                if d > worst_arm[0]:
                    worst_arm = (d, (pi, name, jname))
                if d > tol_arm[t]:
                    problems.append(
                        f"pose {pi}: tendon `{name}` moment arm at `{jname}`: MuJoCo {theirs_arm:.9f} mm, ours {ours_arm:.9f} mm (diff {d:.3e} > {tol_arm[t]:.1e})"
                    )
    problems += check_keyframes(model, data, exp)
    problems += check_couplings(model, exp)
    problems += check_simulation(model, data, exp)

    print(
        f"check_mjcf: {exp['hand']}: {len(exp['poses'])} poses, {len(exp['tendons'])} tendons, {len(exp['joints'])} joints; "
        f"max length diff {worst_len[0]:.3e} mm at {worst_len[1]}, max moment-arm diff {worst_arm[0]:.3e} mm at {worst_arm[1]}"
    )
    if problems:
        for p in problems[:40]:
            print(f"check_mjcf: {exp['hand']}: {p}", file=sys.stderr)
        if len(problems) > 40:
            print(f"check_mjcf: ... and {len(problems) - 40} more", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
