"""The HFM robot model: one MJCF, one typed parameter object read from it.

:class:`HFMParams` is built from the compiled MuJoCo model of
``assets/scene.xml`` (which includes ``assets/hfm.xml``). Geometry, inertias,
limits and safety parameters are *read* from the model, never restated in
Python, so editing the MJCF is the only way (and a sufficient way) to change
the robot. Kinematics (:mod:`hfm_env.kinematics`), casadi dynamics
(:mod:`hfm_env.dynamics`), the simulator and the checks all derive from it.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import pathlib
from dataclasses import dataclass
from types import MappingProxyType

import mujoco
import numpy as np

from hfm_env import safety

ASSETS_DIR = pathlib.Path(__file__).resolve().parent / "assets"
ROBOT_XML = ASSETS_DIR / "hfm.xml"
SCENE_XML = ASSETS_DIR / "scene.xml"
TIP_SITE = "button"
PANEL_SITE = "control_panel"

_DH_TOL = 1e-9


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def load_model(path: str | pathlib.Path = SCENE_XML) -> mujoco.MjModel:
    """Compile an MJCF file into a :class:`mujoco.MjModel`.

    Parameters
    ----------
    path : str or pathlib.Path
        MJCF file; default: the HFM scene (robot, floor, control panel).

    Returns
    -------
    mujoco.MjModel
    """
    return mujoco.MjModel.from_xml_path(str(path))


def hand_spec(scene: str | pathlib.Path = SCENE_XML) -> mujoco.MjSpec:
    """The scene's spec with the user's hand added as a mocap sphere ``hand`` (visual only).

    Parameters
    ----------
    scene : str or pathlib.Path
        Scene MJCF; default: the HFM scene.

    Returns
    -------
    mujoco.MjSpec
    """
    spec = mujoco.MjSpec.from_file(str(scene))
    body = spec.worldbody.add_body(name="hand", mocap=True, pos=[0.8, 0.0, 1.0])
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.04, 0, 0], rgba=[0.95, 0.75, 0.6, 1], contype=0, conaffinity=0
    )
    return spec


def _split_gains(spec: mujoco.MjSpec) -> None:
    """Turn each joint motor into three actuators whose controls carry -Kp, -Kd and the force ``ctrl``.

    Actuators, in this order: ``n`` of force ``length * ctrl`` (the motors themselves, ctrl = -Kp),
    ``n`` of force ``velocity * ctrl`` (``<motor>_kd``, ctrl = -Kd), ``n`` of force ``ctrl``
    (``<motor>_ff``, the single env's ctrl); no actuator limits, the joint clamps their sum at the
    motor's torque limit (``actuatorfrcrange``). MuJoCo adds the forces into each joint in actuator
    order, ``(-Kp q + -Kd qd) + ctrl``, the sum the single env's affine motor clamps.
    """
    motors = list(spec.actuators)
    # each motor's torque limit (Nm): min |ctrlrange| * |gear|, as HFMParams.from_model reads it
    limits = [float(np.min(np.abs(a.ctrlrange)) * abs(a.gear[0])) for a in motors]
    for a in motors:
        if a.trntype != mujoco.mjtTrn.mjTRN_JOINT:
            raise ValueError(f"actuator {a.name!r} must drive a joint to split its gains")
    off = mujoco.mjtLimited.mjLIMITED_FALSE

    def actuator(a: mujoco.MjsActuator, name: str, gain: list[float], fixed: bool = False) -> mujoco.MjsActuator:
        new = a if not name else spec.add_actuator(name=a.name + name, target=a.target, trntype=a.trntype)
        new.gear = a.gear
        new.gaintype = mujoco.mjtGain.mjGAIN_FIXED if fixed else mujoco.mjtGain.mjGAIN_AFFINE
        new.gainprm = gain + [0.0] * (len(new.gainprm) - len(gain))
        new.biastype = mujoco.mjtBias.mjBIAS_NONE
        new.biasprm = [0.0] * len(new.biasprm)
        new.ctrllimited = new.forcelimited = off
        return new

    for a in motors:
        actuator(a, "", [0.0, 1.0, 0.0])  # length * ctrl
    for a in motors:
        actuator(a, "_kd", [0.0, 0.0, 1.0])  # velocity * ctrl
    for a in motors:
        actuator(a, "_ff", [1.0], fixed=True)  # ctrl
    for a, tau in zip(motors, limits, strict=True):
        joint = spec.joint(a.target)
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-tau, tau]
    for key in spec.keys:
        if len(key.ctrl):
            key.ctrl = list(key.ctrl) * 3  # -Kp, -Kd, ctrl (a keyframe's ctrl is never used by the env)


@functools.lru_cache(maxsize=8)
def _compiled_hand_model(scene: str, stamp: tuple[int, int], split_gains: bool) -> mujoco.MjModel:
    """The compiled hand scene, once per file version (``stamp``: mtime in ns, size) and variant."""
    spec = hand_spec(scene)
    if split_gains:
        _split_gains(spec)
    return spec.compile()


def hand_model(scene: str | pathlib.Path = SCENE_XML, *, split_gains: bool = False) -> mujoco.MjModel:
    """A fresh copy of the scene with the user's hand (:func:`hand_spec`), compiled once per process.

    Parameters
    ----------
    scene : str or pathlib.Path
        Scene MJCF; default: the HFM scene. The compile is cached on the file's path, modification
        time and size, and each call copies it (``mj_copyModel``: the same model, a tenth of the
        compile's time).
    split_gains : bool
        Each joint motor as three actuators (:func:`_split_gains`): controls ``-Kp`` (n), ``-Kd``
        (n), the force ``ctrl`` (n), so that many arms with their own PD gains share one model.

    Returns
    -------
    mujoco.MjModel
        The caller's own copy (writing into it changes no other).
    """
    path = pathlib.Path(scene).resolve()
    st = path.stat()
    return copy.copy(_compiled_hand_model(str(path), (st.st_mtime_ns, st.st_size), bool(split_gains)))


def env_model(timestep: float, scene: str | pathlib.Path = SCENE_XML, *, split_gains: bool = False) -> mujoco.MjModel:
    """HFM-v0's simulation model: the hand scene with the env's integrator and motors.

    Semi-implicit Euler, not the MJCF's implicitfast: the tracking controller (inverse-dynamics
    feed-forward plus PD in the actuators' affine bias) then gets the acceleration its feed-forward
    asks for. implicitfast treats the velocity gain implicitly, (M + h Kd) qdd = force, and gave
    1 / (1 + h KD) = 89 % of it: the arm lagged a hard-braking verified plan by 0.02 rad/s per
    period, enough to leave no verified plan one period later (0.0005 rad/s with Euler).

    The motors are affine actuators (the PD gains are written into ``actuator_biasprm[:, 1:3]``
    each period), saturating in force (+-the torque limit) rather than in ctrl; with
    ``split_gains`` the gains are controls instead (:func:`_split_gains`), the model is never
    written to, and many arms share it. Both give the same forces.

    Parameters
    ----------
    timestep : float
        Simulation step (s).
    scene : str or pathlib.Path
        Scene MJCF; default: the HFM scene.
    split_gains : bool
        Each motor as three actuators whose controls carry -Kp, -Kd and the force ``ctrl``.

    Returns
    -------
    mujoco.MjModel
        A fresh copy (:func:`hand_model`).
    """
    model = hand_model(scene, split_gains=split_gains)
    model.opt.timestep = timestep
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    if not split_gains:
        tau_max = np.min(np.abs(model.actuator_ctrlrange), axis=1) * np.abs(model.actuator_gear[:, 0])
        model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_ctrllimited[:] = 0
        model.actuator_forcelimited[:] = 1
        model.actuator_forcerange[:] = np.stack([-tau_max, tau_max], axis=1)
    return model


@dataclass(frozen=True, eq=False)
class LinkInertia:
    """One moving link of the serial chain, as the dynamics need it.

    The link is the body carrying a hinge joint plus every body welded to it
    (e.g. the fixed wrist and panel are welded to the forearm).

    Attributes
    ----------
    body : str
        Name of the MJCF body carrying the joint.
    joint : str
        Name of the hinge joint.
    pos : numpy.ndarray
        (3,) origin of this link's frame in the previous link's frame (m).
    rot : numpy.ndarray
        (3, 3) orientation of this link's frame in the previous link's frame at
        zero joint angle; the joint rotates the frame about ``axis`` after it.
    axis : numpy.ndarray
        (3,) unit joint axis in this link's frame.
    mass : float
        Mass of the link and its welded bodies (kg).
    com : numpy.ndarray
        (3,) centre of mass in this link's frame (m).
    inertia : numpy.ndarray
        (3, 3) inertia tensor about the centre of mass, in this link's frame (kg m^2).
    armature : float
        Reflected rotor inertia of the joint's drive (kg m^2), MJCF ``armature``:
        adds ``armature * qdd`` to the joint torque.
    """

    body: str
    joint: str
    pos: np.ndarray
    rot: np.ndarray
    axis: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    armature: float = 0.0


#: The button is in the user's area SP (prohibited) when it lies more than this (m) beyond the
#: panel plane, on the user's side. The one definition of SP: HFM-v0 counts violations with it,
#: the planner's keep-out constraint and its verifier use it. 1 mm allows for the controller's
#: tracking error (micrometres) and the verifier's between-samples bound; the button's contact
#: point itself lies on the plane (distance 0).
SP_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class PanelArea:
    """The control-panel area SC: a rectangle in the DH base frame.

    Attributes
    ----------
    center : numpy.ndarray
        (3,) centre of the rectangle (m).
    u_axis : numpy.ndarray
        (3,) unit vector along the width (world y here).
    v_axis : numpy.ndarray
        (3,) unit vector along the height.
    normal : numpy.ndarray
        (3,) unit normal, pointing to the user's side SP.
    half_width : float
        Half the extent along ``u_axis`` (m).
    half_height : float
        Half the extent along ``v_axis`` (m).
    """

    center: np.ndarray
    u_axis: np.ndarray
    v_axis: np.ndarray
    normal: np.ndarray
    half_width: float
    half_height: float

    @property
    def width(self) -> float:
        """Extent along ``u_axis`` (m)."""
        return 2.0 * self.half_width

    @property
    def height(self) -> float:
        """Extent along ``v_axis`` (m)."""
        return 2.0 * self.half_height

    def corners(self) -> np.ndarray:
        """The four corners in order around the rectangle, shape (4, 3), m."""
        signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
        return np.array(
            [self.center + su * self.half_width * self.u_axis + sv * self.half_height * self.v_axis for su, sv in signs]
        )

    def point(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Points of the panel plane at panel coordinates (u, v).

        Parameters
        ----------
        u, v : array_like
            Coordinates along ``u_axis`` and ``v_axis`` from the centre (m); the
            rectangle is ``|u| <= half_width, |v| <= half_height``.

        Returns
        -------
        numpy.ndarray
            Shape ``broadcast(u, v).shape + (3,)``, m.
        """
        u = np.asarray(u, dtype=float)[..., None]
        v = np.asarray(v, dtype=float)[..., None]
        return self.center + u * self.u_axis + v * self.v_axis

    def coordinates(self, p: np.ndarray) -> np.ndarray:
        """Panel coordinates ``(u, v, d)`` of points ``p`` (m).

        ``d`` is the signed distance to the panel plane: negative on the robot's
        side (SE), positive on the user's side (SP).

        Parameters
        ----------
        p : array_like
            Points, shape (..., 3), m.

        Returns
        -------
        numpy.ndarray
            Shape (..., 3): ``u``, ``v``, ``d`` in m.
        """
        rel = np.asarray(p, dtype=float) - self.center
        return np.stack([rel @ self.u_axis, rel @ self.v_axis, rel @ self.normal], axis=-1)

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        """Signed distance of points ``p`` (..., 3) to the panel plane (m): > 0 on the user's side."""
        return np.asarray(p, dtype=float) @ self.normal - float(self.normal @ self.center)

    def in_prohibited(self, p: np.ndarray) -> np.ndarray:
        """Whether points ``p`` (..., 3) lie in SP: more than :data:`SP_TOLERANCE` beyond the plane.

        Examples
        --------
        >>> from hfm_env import default_params
        >>> panel = default_params().panel
        >>> bool(panel.in_prohibited(panel.center)), bool(panel.in_prohibited(panel.center + 0.002 * panel.normal))
        (False, True)
        """
        return self.signed_distance(p) > SP_TOLERANCE


@dataclass(frozen=True, eq=False)
class HFMParams:
    """Geometry, inertias, limits and safety parameters of the HFM, in SI units.

    Build it with :meth:`from_mjcf` (or :func:`default_params`); every field is
    read from the compiled MJCF. Arrays are read-only.

    Attributes
    ----------
    mjcf : pathlib.Path
        Robot MJCF (``hfm.xml``).
    scene : pathlib.Path
        Scene MJCF the parameters were read from.
    joint_names : tuple of str
        Planned joints, base to tip (waist, shoulder, elbow).
    l1, l2, l3 : float
        DH lengths of the paper's Table 2 (m).
    q_min, q_max : numpy.ndarray
        Joint range (rad).
    qd_max : numpy.ndarray
        Joint speed limit (rad/s).
    qdd_max : numpy.ndarray
        Joint acceleration limit (rad/s^2).
    tau_max : numpy.ndarray
        Joint torque limit (Nm).
    gravity : numpy.ndarray
        (3,) gravity acceleration in the base frame (m/s^2).
    links : tuple of LinkInertia
        The moving links, base to tip, for the dynamics.
    body_masses : Mapping[str, float]
        Mass of every body of the robot (kg).
    robot_effective_mass : float
        Effective robot mass m_R for ISO/TS 15066 (kg).
    contact_area : float
        Contact area A of the button (mm^2).
    body_region : safety.BodyRegion
        Body region the speed limit protects (the hand of Table 3).
    v_max_ee : float
        ISO/TS 15066 limit on the button's speed, Vs of Eq. (21) (m/s).
    panel : PanelArea
        Control-panel area SC.
    digest : str
        SHA-256 of the MJCF sources; keys caches of compiled code.
    """

    mjcf: pathlib.Path
    scene: pathlib.Path
    joint_names: tuple[str, ...]
    l1: float
    l2: float
    l3: float
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    tau_max: np.ndarray
    gravity: np.ndarray
    links: tuple[LinkInertia, ...]
    body_masses: MappingProxyType[str, float]
    robot_effective_mass: float
    contact_area: float
    body_region: safety.BodyRegion
    v_max_ee: float
    panel: PanelArea
    digest: str

    @property
    def n_joints(self) -> int:
        """Number of planned joints (3)."""
        return len(self.joint_names)

    @property
    def dh(self) -> dict[str, float]:
        """DH lengths ``{"l1", "l2", "l3"}`` (m)."""
        return {"l1": self.l1, "l2": self.l2, "l3": self.l3}

    @classmethod
    def from_mjcf(cls, scene: str | pathlib.Path = SCENE_XML, robot: str | pathlib.Path | None = None) -> HFMParams:
        """Read the parameters from a scene MJCF that includes the robot.

        Parameters
        ----------
        scene : str or pathlib.Path
            Scene file holding the robot and the ``control_panel`` site.
        robot : str or pathlib.Path, optional
            The robot file the scene includes (reported as ``mjcf``); default:
            ``hfm.xml`` beside the scene.

        Returns
        -------
        HFMParams

        Raises
        ------
        ValueError
            If the model is not the 3-joint DH chain this project plans for, or
            misses a required element (``button`` / ``control_panel`` sites,
            ``hfm/*`` numerics, actuators).
        """
        scene = pathlib.Path(scene).resolve()
        robot = scene.with_name(ROBOT_XML.name) if robot is None else pathlib.Path(robot).resolve()
        return cls.from_model(load_model(scene), scene=scene, robot=robot)

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, scene: pathlib.Path = SCENE_XML, robot: pathlib.Path = ROBOT_XML
    ) -> HFMParams:
        """Read the parameters from a compiled model (see :meth:`from_mjcf`)."""
        links = _links(model)
        joint_names = tuple(link.joint for link in links)
        if len(links) != 3:
            raise ValueError(f"the HFM model must have 3 hinge joints; found {len(links)}: {joint_names}")
        l1, l2, l3 = _dh_lengths(model, links)
        jids = [model.joint(name).id for name in joint_names]
        q_min, q_max = model.jnt_range[jids, 0], model.jnt_range[jids, 1]
        if not np.all(model.jnt_limited[jids]):
            raise ValueError("every joint of the HFM model must have a range")
        tau_max = np.empty(3)
        for i, jid in enumerate(jids):
            acts = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == jid]
            if len(acts) != 1:
                raise ValueError(f"joint {joint_names[i]!r} needs exactly one motor; found {len(acts)}")
            tau_max[i] = min(np.abs(model.actuator_ctrlrange[acts[0]]) * abs(model.actuator_gear[acts[0], 0]))
        region = safety.HAND
        m_r = float(_numeric(model, "hfm/robot_effective_mass", 1)[0])
        area = float(_numeric(model, "hfm/contact_area", 1)[0])
        robot_bodies = [i for i in range(1, model.nbody) if model.body_rootid[i] == model.body("base").id]
        return cls(
            mjcf=pathlib.Path(robot).resolve(),
            scene=pathlib.Path(scene).resolve(),
            joint_names=joint_names,
            l1=l1,
            l2=l2,
            l3=l3,
            q_min=_frozen(q_min),
            q_max=_frozen(q_max),
            qd_max=_frozen(_numeric(model, "hfm/qd_max", 3)),
            qdd_max=_frozen(_numeric(model, "hfm/qdd_max", 3)),
            tau_max=_frozen(tau_max),
            gravity=_frozen(model.opt.gravity),
            links=links,
            body_masses=MappingProxyType({model.body(i).name: float(model.body_mass[i]) for i in robot_bodies}),
            robot_effective_mass=m_r,
            contact_area=area,
            body_region=region,
            v_max_ee=safety.max_relative_speed(region, m_r, area),
            panel=_panel(model),
            digest=_digest(scene, robot),
        )


def _numeric(model: mujoco.MjModel, name: str, size: int) -> np.ndarray:
    try:
        data = np.array(model.numeric(name).data, dtype=float)
    except KeyError as exc:
        raise ValueError(f"the MJCF must define <numeric name={name!r}> in <custom>") from exc
    if data.shape != (size,):
        raise ValueError(f"<numeric name={name!r}> must hold {size} numbers; got {data.shape[0]}")
    return data


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _in_ancestor(model: mujoco.MjModel, body: int, ancestor: int) -> tuple[np.ndarray, np.ndarray]:
    """Pose (pos, rot) of ``body``'s frame (at zero joint angles) in ``ancestor``'s frame.

    Composed from the static ``body_pos`` / ``body_quat`` arrays, so that exact
    MJCF numbers stay exact (no round trip through world coordinates).
    """
    pos, rot = np.zeros(3), np.eye(3)
    while body != ancestor:
        if body == 0:
            raise ValueError(f"body {ancestor} is not an ancestor")
        rot_b = _quat_mat(model.body_quat[body])
        pos = model.body_pos[body] + rot_b @ pos
        rot = rot_b @ rot
        body = model.body_parentid[body]
    return pos, rot


def _links(model: mujoco.MjModel) -> tuple[LinkInertia, ...]:
    """Moving links of the serial chain, with welded descendants merged in."""
    links: list[LinkInertia] = []
    prev_body = 0  # world
    for b in range(1, model.nbody):
        if model.body_jntnum[b] == 0:
            continue
        if model.body_jntnum[b] != 1:
            raise ValueError(f"body {model.body(b).name!r} must carry exactly one joint")
        j = model.body_jntadr[b]
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"joint {model.joint(j).name!r} must be a hinge")
        dof = model.jnt_dofadr[j]
        if model.dof_damping[dof] != 0 or model.dof_frictionloss[dof] != 0:
            raise ValueError(f"joint {model.joint(j).name!r}: damping and frictionloss must be 0 (not in the dynamics)")
        if np.linalg.norm(model.jnt_pos[j]) > _DH_TOL:
            raise ValueError(f"joint {model.joint(j).name!r} must sit at its body's origin (pos 0 0 0)")
        if model.body_weldid[model.body_parentid[b]] != prev_body:
            raise ValueError("the HFM model must be a serial chain of hinge joints")
        pos, rot = _in_ancestor(model, b, prev_body)
        # merge the inertias of b and of every body welded to it, in b's frame
        members = [c for c in range(model.nbody) if model.body_weldid[c] == b]
        masses = np.array([model.body_mass[c] for c in members])
        coms, inertias = [], []
        for c in members:
            pos_c, rot_c = _in_ancestor(model, c, b)
            coms.append(pos_c + rot_c @ model.body_ipos[c])
            rot_i = rot_c @ _quat_mat(model.body_iquat[c])
            inertias.append(rot_i @ np.diag(model.body_inertia[c]) @ rot_i.T)
        mass = float(masses.sum())
        com = masses @ np.array(coms) / mass
        inertia = np.zeros((3, 3))
        for m_c, c_c, i_c in zip(masses, coms, inertias, strict=True):
            d = c_c - com
            inertia += i_c + m_c * (d @ d * np.eye(3) - np.outer(d, d))
        links.append(
            LinkInertia(
                body=model.body(b).name,
                joint=model.joint(j).name,
                pos=_frozen(pos),
                rot=_frozen(rot),
                axis=_frozen(model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])),
                mass=mass,
                com=_frozen(com),
                inertia=_frozen(inertia),
                armature=float(model.dof_armature[model.jnt_dofadr[j]]),
            )
        )
        prev_body = b
    return tuple(links)


def _dh_lengths(model: mujoco.MjModel, links: tuple[LinkInertia, ...]) -> tuple[float, float, float]:
    """Check that the chain is the paper's DH table and return (l1, l2, l3)."""
    z = np.array([0.0, 0.0, 1.0])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Rx(-pi/2)
    l1 = float(links[1].pos[2])
    l2 = float(links[2].pos[0])
    site = model.site(TIP_SITE) if TIP_SITE in _names(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite) else None
    if site is None:
        raise ValueError(f"the HFM model must have a site named {TIP_SITE!r} at the button point")
    pos_s, rot_s = _in_ancestor(model, int(site.bodyid[0]), model.body(links[2].body).id)
    tip = pos_s + rot_s @ model.site_pos[site.id]
    l3 = float(tip[0])
    expected = [
        (links[0].pos, np.zeros(3), links[0].rot, np.eye(3)),
        (links[1].pos, np.array([0.0, 0.0, l1]), links[1].rot, rx),
        (links[2].pos, np.array([l2, 0.0, 0.0]), links[2].rot, np.eye(3)),
    ]
    for i, (pos, pos_ref, rot, rot_ref) in enumerate(expected):
        if not (np.allclose(pos, pos_ref, atol=_DH_TOL) and np.allclose(rot, rot_ref, atol=_DH_TOL)):
            raise ValueError(f"link {links[i].body!r} does not follow the DH table of the paper (Table 2)")
        if not np.allclose(links[i].axis, z, atol=_DH_TOL):
            raise ValueError(f"joint {links[i].joint!r} must rotate about its body's z axis")
    if not np.allclose(tip, [l3, 0.0, 0.0], atol=_DH_TOL):
        raise ValueError(f"site {TIP_SITE!r} must lie on the forearm's x axis (DH a3 = l3)")
    if min(l1, l2, l3) <= 0:
        raise ValueError(f"DH lengths must be positive; got l1={l1}, l2={l2}, l3={l3}")
    return l1, l2, l3


def _names(model: mujoco.MjModel, objtype: mujoco.mjtObj, n: int) -> set[str]:
    return {mujoco.mj_id2name(model, objtype, i) for i in range(n)}


def _panel(model: mujoco.MjModel) -> PanelArea:
    if PANEL_SITE not in _names(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite):
        raise ValueError(f"the scene must have a box site named {PANEL_SITE!r} (the control-panel area SC)")
    site = model.site(PANEL_SITE)
    if site.bodyid[0] != 0:
        raise ValueError(f"site {PANEL_SITE!r} must be fixed in the world")
    rot = _quat_mat(model.site_quat[site.id])
    return PanelArea(
        center=_frozen(model.site_pos[site.id]),
        u_axis=_frozen(rot[:, 0]),
        v_axis=_frozen(rot[:, 1]),
        normal=_frozen(rot[:, 2]),
        half_width=float(site.size[0]),
        half_height=float(site.size[1]),
    )


def _digest(*files: pathlib.Path) -> str:
    h = hashlib.sha256()
    for f in files:
        path = pathlib.Path(f)
        h.update(path.name.encode())
        h.update(path.read_bytes() if path.is_file() else b"")
    return h.hexdigest()


@functools.cache
def default_params() -> HFMParams:
    """The parameters of the shipped model (read once, then cached).

    Returns
    -------
    HFMParams
    """
    return HFMParams.from_mjcf(SCENE_XML)


def limits_hash(params: HFMParams) -> str:
    """Hash of the model digest and every limit the optima depend on (databases and checkpoints record it)."""
    blob = json.dumps(
        {
            "digest": params.digest,
            "q": [params.q_min.tolist(), params.q_max.tolist()],
            "qd": params.qd_max.tolist(),
            "qdd": params.qdd_max.tolist(),
            "tau": params.tau_max.tolist(),
            "v": params.v_max_ee,
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:20]
