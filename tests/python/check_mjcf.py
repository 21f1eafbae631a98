#!/usr/bin/env python3
"""Checks an exported MJCF hand against our own forward solve.

Usage: check_mjcf.py MODEL.xml EXPECTED.json

EXPECTED.json (written by tests/mjcf_mujoco.rs) holds the joint and tendon names, the joint
limits, a few poses (radians) and, at each, our tendon lengths and moment arms (mm). This loads
the model with MuJoCo, sets each pose by joint name, runs the position stage and compares
MuJoCo's tendon lengths (plus the model's `TENDON.length_offset` numeric) and -ten_J with ours.
Then it simulates: the narrowing abduction ranges (our bounds sampled in `abduction_limits`)
and the couplings must hold against the joints pushed as hard as a tendon can (`push_nm`).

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


def through_excursions(model, jac):
    """The tendon Jacobian with each excursion joint's column carried on to the hand's joints
    through its string (the equality holds the excursion at the string's length minus a
    constant): a tendon over excursion joints then has its moment arms at the joints."""
    jac = jac.copy()
    for j in range(model.njnt):
        name = model.joint(j).name
        if name.endswith(EXCURSION):
            e = model.jnt_dofadr[j]
            string = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, name[: -len(EXCURSION)])
            jac += np.outer(jac[:, e], jac[string, :])
            jac[:, e] = 0.0
    return jac


def model_id(model, obj, kind, name, problems):
    """The id of the `kind` called `name`, or -1 with the problem noted."""
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        problems.append(f"{kind} `{name}` is not in the model")
    return i


def joint_id(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


EXCURSION = ".excursion"


def excursions_at(model, data):
    """Each excursion joint's value that agrees with the hand's pose in `data.qpos`: its
    string's length minus the length at qpos0 (every joint zero), as its equality holds it.
    Returns [(qpos address, value)]."""
    at_zero = mujoco.MjData(model)
    mujoco.mj_fwdPosition(model, at_zero)
    mujoco.mj_fwdPosition(model, data)
    out = []
    for j in range(model.njnt):
        name = model.joint(j).name
        if name.endswith(EXCURSION):
            t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, name[: -len(EXCURSION)])
            out.append((model.jnt_qposadr[j], data.ten_length[t] - at_zero.ten_length[t]))
    return out


def set_pose(model, data, names, q_rad):
    """Resets `data` to the hand's pose (joints by name), the excursion joints agreeing with
    it, and runs the position stage."""
    mujoco.mj_resetData(model, data)
    for name, q in zip(names, q_rad):
        data.qpos[joint_dof(model, name)[0]] = q
    for adr, value in excursions_at(model, data):
        data.qpos[adr] = value
    mujoco.mj_fwdPosition(model, data)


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
        for adr, value in excursions_at(model, data):
            if abs(data.qpos[adr] - value) > 1e-9:
                problems.append(f"keyframe `{key['name']}`: excursion at qpos[{adr}] {data.qpos[adr]}, its string says {value}")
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
    state finite, the joints within their limits (the narrowing abduction ranges too) and the
    couplings held (0.5 degree)."""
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
    for lim in exp["abduction_limits"]:
        flex = data.qpos[joint_dof(model, lim["flexion"])[0]]
        abd = data.qpos[joint_dof(model, lim["abduction"])[0]]
        for side in (1, -1):
            gap = outside_abduction_limit(lim, flex, abd, side)
            if gap > tol:
                problems.append(f"simulation: abduction `{lim['abduction']}` {np.degrees(gap):.3f} deg outside its narrowing range")
    for follower, leader, ratio in exp["couplings"]:
        qf = data.qpos[model.jnt_qposadr[joint_id(model, follower)]]
        ql = data.qpos[model.jnt_qposadr[joint_id(model, leader)]]
        if abs(qf - ratio * ql) > tol:
            problems.append(f"simulation: coupling `{follower}` = {ratio} `{leader}` off by {np.degrees(qf - ratio * ql):.3f} deg")
    return problems


def joint_dof(model, name):
    j = joint_id(model, name)
    return model.jnt_qposadr[j], model.jnt_dofadr[j]


def narrowing_tendons(model):
    """The tendons that are limited: the export limits only the narrowing abduction range's."""
    return [t for t in range(model.ntendon) if model.tendon_limited[t]]


def push_into_abduction_limit(model, data, lim, flex_target, side, push_nm):
    """Holds the flexion joint near `flex_target` (a PD torque, 30 Hz at the joint's own inertia)
    and pushes the abduction joint outward (`side` +1: toward its upper limit) with `push_nm`
    for 1.5 s. Returns the final (flexion, abduction) in radians."""
    qf, df = joint_dof(model, lim["flexion"])
    qa, da = joint_dof(model, lim["abduction"])
    mujoco.mj_resetData(model, data)
    w = 2 * np.pi * 30.0
    kp, kd = model.dof_M0[df] * w * w, 2 * model.dof_M0[df] * w
    for _ in range(int(1.5 / model.opt.timestep)):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[df] = kp * (flex_target - data.qpos[qf]) - kd * data.qvel[df]
        data.qfrc_applied[da] = side * push_nm
        mujoco.mj_step(model, data)
    return data.qpos[qf], data.qpos[qa]


def outside_abduction_limit(lim, flex, abd, side):
    """How far (radians) `abd` is beyond our bound on `side` at `flex` (negative: inside). The
    table samples our bounds at the kinks (0 and the flexion limits), so interpolating it is
    exact."""
    table = np.asarray(lim["table"])
    bound = np.interp(flex, table[:, 0], table[:, 2] if side > 0 else table[:, 1])
    return side * (abd - bound)


def check_abduction_limits(model, data, exp):
    """MuJoCo's physics keeps each finger inside its narrowing abduction range: pushed outward
    as hard as its strongest tendon can at five flexions (hyperextended, a quarter to full), the
    abduction ends on our bound within the tolerance (inside it, and not held short of it). With
    the narrowing limits switched off (the export before them) the finger must get out, or the
    check proves nothing. Returns (problems, worst distance to the bound, least escape)."""
    problems = []
    tol = exp["tolerance_narrowing_rad"]
    limited = narrowing_tendons(model)
    worst, least_escape = 0.0, np.inf
    for lim in exp["abduction_limits"]:
        table = np.asarray(lim["table"])
        flex_min, flex_max = table[0, 0], table[-1, 0]
        push = exp["push_nm"][lim["abduction"]]
        for frac in (None, 0.25, 0.5, 0.75, 1.0):
            target = flex_min if frac is None else frac * flex_max
            for side in (1, -1):
                model.tendon_limited[limited] = 1
                flex, abd = push_into_abduction_limit(model, data, lim, target, side, push)
                gap = outside_abduction_limit(lim, flex, abd, side)
                worst = max(worst, abs(gap))
                if abs(gap) > tol:
                    where = "outside" if gap > 0 else "short of"
                    problems.append(
                        f"abduction `{lim['abduction']}` pushed {'up' if side > 0 else 'down'} at flexion "
                        f"{np.degrees(flex):.2f} deg: {np.degrees(abs(gap)):.4f} deg {where} our bound "
                        f"(tolerance {np.degrees(tol):.3f} deg)"
                    )
                if frac is not None and frac >= 0.5:
                    model.tendon_limited[limited] = 0
                    flex, abd = push_into_abduction_limit(model, data, lim, target, side, push)
                    escape = outside_abduction_limit(lim, flex, abd, side)
                    least_escape = min(least_escape, escape)
                    if escape < 10 * tol:
                        problems.append(
                            f"abduction `{lim['abduction']}` without the narrowing limits stays within "
                            f"{np.degrees(escape):.4f} deg of our bound at flexion {np.degrees(flex):.2f} deg: "
                            "the check would not see a missing limit"
                        )
    model.tendon_limited[limited] = 1
    return problems, worst, least_escape


def check_couplings_hold(model, data, exp):
    """Each coupling holds against its leader and follower pushed apart as hard as the strongest
    tendon at the follower can, within the narrowing tolerance."""
    problems = []
    tol = exp["tolerance_narrowing_rad"]
    worst = 0.0
    for follower, leader, ratio in exp["couplings"]:
        qf, df = joint_dof(model, follower)
        ql, dl = joint_dof(model, leader)
        push = exp["push_nm"][follower]
        for side in (1, -1):
            mujoco.mj_resetData(model, data)
            for _ in range(int(1.0 / model.opt.timestep)):
                data.qfrc_applied[:] = 0.0
                data.qfrc_applied[df] = side * push
                data.qfrc_applied[dl] = -side * push
                mujoco.mj_step(model, data)
            off = data.qpos[qf] - ratio * data.qpos[ql]
            worst = max(worst, abs(off))
            if abs(off) > tol:
                problems.append(
                    f"coupling `{follower}` = {ratio} `{leader}` pushed apart with {push:.3f} N m: off by "
                    f"{np.degrees(off):.4f} deg (tolerance {np.degrees(tol):.3f} deg)"
                )
    return problems, worst


def check_strings(model, data, exp):
    """Each slip of a tendon that splits is a tendon of its own whose length (plus its
    `SLIP.length_offset`) is ours at every pose."""
    problems, worst = [], 0.0
    unit_mm = float(exp["model_unit_mm"])
    for s in exp["strings"]:
        tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, s["name"])
        if tid < 0:
            problems.append(f"slip `{s['name']}` is not a tendon of the model")
            continue
        offset = float(model.numeric(f"{s['name']}.length_offset").data[0])
        for pi, (pose, ours) in enumerate(zip(exp["poses"], s["lengths_mm"])):
            set_pose(model, data, exp["joints"], pose["q_rad"])
            diff = abs((data.ten_length[tid] + offset) * unit_mm - ours)
            worst = max(worst, diff)
            if diff > s["tolerance_mm"]:
                problems.append(f"pose {pi}: slip `{s['name']}` length off ours by {diff:.3e} mm")
    return problems, worst


def settle_on_springs(model, data, exp, commanded_mm):
    """MuJoCo's pose with each tendon a one-sided spring of our stiffness pulling once its path
    is longer than the commanded string (each motor turned into a position actuator on the
    tendon's length, pulling only), no gravity (ours has none), after 3 s of implicit steps."""
    unit_mm = float(exp["model_unit_mm"])
    saved = (model.opt.gravity.copy(), model.opt.integrator)
    model.opt.gravity[:] = 0.0
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for i, name in enumerate(exp["tendons"]):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        kp = exp["tendon_stiffness_n_per_mm"][i] * unit_mm
        model.actuator_gainprm[a, 0] = kp
        model.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_biasprm[a, :3] = [0.0, -kp, -0.002 * kp]
        model.actuator_ctrllimited[a] = 0
        model.actuator_forcelimited[a] = 1
        model.actuator_forcerange[a] = [-1e9, 0.0]
    mujoco.mj_resetData(model, data)
    for i, name in enumerate(exp["tendons"]):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        offset = float(model.numeric(f"{name}.length_offset").data[0])
        data.ctrl[a] = commanded_mm[i] / unit_mm - offset
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    q = np.array([data.qpos[joint_dof(model, n)[0]] for n in exp["joints"]])
    model.opt.gravity[:], model.opt.integrator = saved
    return q


def check_equilibria(xml_path, exp):
    """Where fingers depend on each other (a shared spool, links), MuJoCo settles where our
    spring equilibrium does, joint by joint within the tolerance; where a pulled finger drags
    its neighbour through links, the neighbour flexes (over 1 degree) and stays put (under a
    tenth of that) with the links' springs switched off, or the check proves nothing."""
    problems, worst, worst_at, report = [], 0.0, None, []
    tol = exp["tolerance_equilibrium_rad"]
    for eq in exp["equilibria"]:
        model = mujoco.MjModel.from_xml_path(xml_path)
        data = mujoco.MjData(model)
        q = settle_on_springs(model, data, exp, eq["commanded_mm"])
        ours = np.asarray(eq["joints_rad"])
        if not np.all(np.isfinite(q)):
            problems.append(f"equilibrium `{eq['name']}`: the state is not finite")
            continue
        off = np.abs(q - ours)
        j = int(off.argmax())
        if off[j] >= worst:
            worst, worst_at = float(off[j]), f"{exp['joints'][j]} in `{eq['name']}`"
        for j in np.nonzero(off > tol)[0]:
            problems.append(
                f"equilibrium `{eq['name']}`: joint `{exp['joints'][j]}` MuJoCo {np.degrees(q[j]):.3f} deg, ours {np.degrees(ours[j]):.3f} deg"
            )
        finger = eq["dragged"]
        if finger:
            # The dragged finger's flexion (MCP, PIP, DIP) from rest, with and without links.
            idx = [exp["joints"].index(f"{finger}.{j}") for j in ("mcp_flex", "pip", "dip")]
            rest = np.asarray(eq["rest_rad"])
            flexion = lambda v: float(np.degrees(sum(v[i] - rest[i] for i in idx)))
            links = [t for t in range(model.ntendon) if model.tendon(t).name.endswith(".link")]
            model.tendon_stiffness[links] = 0.0
            unlinked = settle_on_springs(model, data, exp, eq["commanded_mm"])
            report.append(
                f"`{eq['name']}` drags the {finger} {flexion(q):+.2f} deg (ours {flexion(ours):+.2f}), "
                f"{flexion(unlinked):+.2f} deg without the links"
            )
            if not flexion(q) > 1.0 or abs(flexion(unlinked)) > 0.1 * flexion(q):
                problems.append(f"equilibrium `{eq['name']}`: MuJoCo does not show the {finger} dragged by the links")
    return problems, (worst, worst_at), report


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
        set_pose(model, data, exp["joints"], pose["q_rad"])
        jac = through_excursions(model, dense_tendon_jacobian(model, data))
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
    limit_problems, worst_bound, least_escape = check_abduction_limits(model, data, exp)
    problems += limit_problems
    coupling_problems, worst_coupling = check_couplings_hold(model, data, exp)
    problems += coupling_problems
    string_problems, worst_string = check_strings(model, data, exp)
    problems += string_problems
    eq_problems, worst_eq, eq_report = check_equilibria(xml_path, exp)
    problems += eq_problems

    print(
        f"check_mjcf: {exp['hand']}: {len(exp['poses'])} poses, {len(exp['tendons'])} tendons, {len(exp['joints'])} joints; "
        f"max length diff {worst_len[0]:.3e} mm at {worst_len[1]}, max moment-arm diff {worst_arm[0]:.3e} mm at {worst_arm[1]}; "
        f"{len(exp['abduction_limits'])} narrowing abduction ranges pushed on: max {np.degrees(worst_bound):.4f} deg from the bound"
        + (f", at least {np.degrees(least_escape):.2f} deg out without the limits; " if exp["abduction_limits"] else "; ")
        + f"{len(exp['couplings'])} couplings pushed apart: max {np.degrees(worst_coupling):.4f} deg off; "
        f"{len(exp['strings'])} slips: max length diff {worst_string:.3e} mm; "
        f"{len(exp['equilibria'])} spring equilibria: max {np.degrees(worst_eq[0]):.4f} deg from ours at {worst_eq[1]}"
        + "".join(f"; {r}" for r in eq_report)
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
