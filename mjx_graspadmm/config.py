"""Frozen configuration dataclasses for every stage, loaded from YAML plus CLI overrides.

The defaults reproduce the GraspADMM paper and its peers' constants (Dexonomy's optimisation
scene, initialisation and post-filters; DexGraspBench's six-disturbance evaluation); each
section's docstring names the source of its constants. A config file is a mapping ``section
-> {key: value}``; command-line overrides are ``section.key=value`` strings parsed as YAML.
Unknown sections or keys and values of the wrong type raise :class:`ConfigError` naming the
offending ``section.key`` and where it came from.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from mjx_graspadmm.config_rules import (  # noqa: F401 - re-exported
    RENDER_BACKENDS, RULES, ConfigError, check_keys, check_relations, check_runtime, coerce)
from mjx_graspadmm.fileio import read_yaml, write_text_atomic


@dataclass(frozen=True)
class ObjectConfig:
    """Object assets: normalisation, sizes, convex pieces and mesh-tensor budgets."""

    # Object sizes in metres = bounding-box half-diagonal after normalisation (Dexonomy: the
    # mesh is normalised to half-diagonal 1 and scaled by the size, 0.05-0.20 m).
    sizes: tuple[float, ...] = (0.05, 0.08, 0.11, 0.14, 0.17, 0.20)
    # Fixed number of convex pieces P in the MJX optimisation scene (padded / merged to fit).
    num_pieces: int = 16
    # Hull-vertex budget per piece in the MJX scene (MuJoCo maxhullvert).
    gpu_max_hull_vertices: int = 64
    # Hull-vertex budget per piece in the exact CPU validation scene.
    cpu_max_hull_vertices: int = 64
    # Surface triangles F of the padded mesh tensor (meshes are simplified to fit).
    max_faces: int = 2048
    # Voxel grid cells per axis for the closest-point acceleration structure.
    grid_resolution: int = 24
    # Candidate triangles per voxel cell (padded).
    max_faces_per_cell: int = 256
    # Grid margin around the bounding box (normalised units; 0.3 = 3 cm at size 0.1 m):
    # closest-point queries within this distance of the surface are certified exact.
    grid_margin: float = 0.3
    # CoACD concavity threshold for objects without their own convex pieces.
    coacd_threshold: float = 0.05
    # Preprocessing cache folder ("" = ~/.cache/mjx_graspadmm).
    cache_dir: str = ""
    # Refinement surface: "mesh", "pieces" (union of the validation pieces) or "auto" (the union
    # when the pieces deviate from the mesh by more than surface_tolerance, p90, normalised units:
    # 0.01 = 1 mm at size 0.1 m; see assets.objects). The validation collides with the pieces
    # only: targets on a mesh they do not follow leave fingers off them (025_mug 0.08 m, rim 3 mm
    # above its pieces: 8 of 16 grasps failed `contact` on the mesh, 14 of 16 passed on the
    # union). Where the union would overflow the closest-point grid, auto keeps the mesh.
    surface: str = "auto"
    surface_tolerance: float = 0.01


@dataclass(frozen=True)
class QualityConfig:
    """Force-closure QP metric e (GraspADMM: mu 0.1, lb 0.01 in the ADMM loop; mu 0.6, lb 0,
    accept e <= 1e-3 in the post-filter)."""

    # Friction-pyramid edges per contact (4 or 8); plus 2 torsional edges when mu_t > 0.
    num_edges: int = 4
    # In the ADMM loop.
    loop_mu: float = 0.1
    loop_mu_t: float = 0.0
    loop_lb: float = 0.01
    # FISTA iterations per in-loop call (warm-started from the previous ADMM iteration), of
    # which the first run on the torque-reweighted objective (a better-conditioned warm-up;
    # same minimisers when e* = 0); 0 keeps a warm start on the exact objective throughout.
    loop_iterations: int = 50
    loop_warmup_iterations: int = 0
    # In the post-filter.
    filter_mu: float = 0.6
    filter_mu_t: float = 0.0
    filter_lb: float = 0.0
    # Post-filter: cold start, warm-up on the reweighted objective then the exact objective.
    filter_iterations: int = 1500
    filter_warmup_iterations: int = 500
    filter_threshold: float = 1e-3


@dataclass(frozen=True)
class SceneConfig:
    """Optimisation scene (Dexonomy and GraspADMM: timestep 0.002 s, kp 5, loose root weld) and
    evaluation scene (DexGraspBench: timestep 0.004 s, kp 5, friction 0.6 / 0.02, object
    0.1 kg)."""

    opt_timestep: float = 0.002   # optimisation-scene timestep (s), Dexonomy's
    # Torque scale of the soft weld holding the hand root to its mocap body (Dexonomy).
    opt_weld_torquescale: float = 10.0
    # Dexonomy's loose optimisation weld (d0 0.01 .. dmax 0.095 over 1 m): springs move the wrist.
    opt_weld_solimp: tuple[float, float, float, float, float] = (0.01, 0.095, 1.0, 0.5, 2.0)
    # Position-actuator gain and joint-limit margin (rad) of the optimisation scene (Dexonomy).
    opt_kp: float = 5.0
    joint_margin: float = 0.1
    # The optimisation scene's Newton / line-search budget. MuJoCo's 100 / 50 (Dexonomy's) cost
    # MJX every line-search step in every world; 10 / 8 refines 1.75x faster at the same GSR.
    opt_solver_iterations: int = 10
    opt_ls_iterations: int = 8
    # Contact softness of the optimisation scene, set on the hand geoms, the object pieces
    # (MuJoCo averages the two sides) and the joint limits, as Dexonomy does.
    hand_solref: tuple[float, float] = (0.005, 1.0)
    hand_solimp: tuple[float, float, float, float, float] = (0.9, 0.99, 0.001, 0.5, 2.0)
    # DexGraspBench's evaluation scene: timestep (s), actuator gain, noslip iterations,
    # impedance ratio of the elliptic cones, and the solimp of the hand-root weld.
    eval_timestep: float = 0.004
    eval_kp: float = 5.0
    eval_noslip_iterations: int = 2
    eval_impratio: float = 10.0
    eval_weld_solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    # Contact softness DexGraspBench sets on every hand geom of its evaluation scene (its
    # MjHO._add_hand: the Shadow hand file's values, "larger force with smaller
    # penetration"; the last two solimp values stay MuJoCo's); the object keeps MuJoCo's
    # defaults and MuJoCo averages the two sides.
    eval_hand_solref: tuple[float, float] = (0.005, 1.0)
    eval_hand_solimp: tuple[float, float, float, float, float] = (0.5, 0.99, 0.0001, 0.5, 2.0)
    # Object mass in evaluation (kg) and its sliding / torsional friction (DexGraspBench; the
    # paper's hard variant lowers the friction to 0.5 ... 0.1 with no torsion).
    object_mass: float = 0.1
    friction: float = 0.6
    torsional_friction: float = 0.02
    # MJX collision budget (custom numerics max_geom_pairs / max_contact_points). MJX's own
    # cull ranks a group's pairs by distance to a piece's centre and dropped fingertips pressing
    # a face (cracker box at 0.14 m, 3 of 16 grasps 2.8-3.5 mm deep at 8): 0 = no MJX cull.
    mjx_max_geom_pairs: int = 0
    mjx_max_contact_points: int = 32
    # Exact broadphase (mjx_collision): the hand-sphere / hand-box x piece pairs per candidate
    # nearest by bounding box kept for MJX's narrowphase, exactly MJX's step while no more reach
    # their box (refined mug: <= 70 of 1,968 spheres); 0 = every pair (mjx.step itself). The
    # Allegro's real links are 17 boxes: at 2 box pairs its links passed through the object
    # (CPU, 3 objects x 3 sizes x 16: 33 of 144 attempts rejected for penetration, mostly the
    # distal boxes), at 16 one was and GSR rose from 45.1 to 56.9 %. Of 288 such grasps, the
    # box pairs reaching their piece's box were median 7, at most 31: 32 keeps every one.
    mjx_sphere_pairs: int = 96
    mjx_box_pairs: int = 32
    # MJX backend: "jax" (default) or "warp" (needs warp-lang).
    mjx_impl: str = "jax"
    # MJX has no mesh margins: the object's collision hulls are inflated by this much (m) so
    # the soft contacts settle just outside the real pieces (see assets.pieces.inflate_hull).
    mjx_object_inflation: float = 1e-3
    # MJX's capsule-mesh collider misses a capsule over a vertex or a sliver face's neighbour
    # (YCB apple, cracker box at 0.08 m: fingertips sank 0.2-0.9 mm with no MJX contact); its
    # sphere-mesh one is exact. With a spacing > 0 (m), each hand capsule collides with the
    # object as a chain of spheres of its radius this far apart at most (it stands out of the
    # chain by r - sqrt(r^2 - (spacing/2)^2): 0.26 mm for 12 mm links at 5 mm); 0 = capsules.
    mjx_capsule_spheres: float = 0.005
    # Finger self-collision in the MJX scene: the last N links of each finger collide with the
    # last N links of every other finger (explicit pairs); 0 = no hand-hand pairs (checked
    # on the CPU only, where 4-finger grasps then fail for self-penetration).
    mjx_self_collision_links: int = 3


@dataclass(frozen=True)
class InitConfig:
    """Dexonomy-style sampling-based initialisation (GraspADMM paper §III-A)."""

    surface_points: int = 1024
    rotations: int = 8
    hypotheses: int = 8192   # per object-size; per template with per_template / per_category
    align_steps: int = 100
    align_lr: float = 1e-2
    attempts: int = 100
    max_alignment_distance: float = 0.005
    max_normal_misalignment: float = 0.5
    # Penetration screen: "skeleton" (Dexonomy: no centre of the hand's covering spheres --
    # the links' axes, the palm's core -- inside the object, so a link may dip in by up to its
    # radius) or "spheres" (the spheres penetrate at most max_penetration, m: at 0.17-0.20 m
    # it passed no hypothesis on 3 of the 4 large round object-sizes measured).
    penetration_check: str = "skeleton"
    max_penetration: float = 0.005
    qp_threshold: float = 1.0
    # Friction of that QP screen, tangential and torsional (the evaluation filter's 0.6 / 0 by
    # default; Dexonomy's initialisation screens at 0.2 / 0.001 against 0.01).
    qp_mu: float = 0.6
    qp_mu_t: float = 0.0
    # Projected-gradient iterations of the (loose) QP screen at initialisation.
    qp_iterations: int = 100
    # How the attempts are shared among the templates: "per_template" (every template its share,
    # padded with rejected hypotheses as Dexonomy pads each template's run), "per_category" (every
    # category its share, then every template of it), "pooled" (farthest points over all valid
    # hypotheses: 8.8 GSR points higher on 4 shared objects with the fingertip templates), or
    # "auto": per_category for taxonomy (type-aware) templates, else pooled.
    selection: str = "auto"
    # The pool the attempts are drawn from, as a multiple of ``attempts``: the valid hypotheses
    # of lowest screen QP residual (Dexonomy keeps <= 100 per template after its QP screen and
    # draws its 10 final ones from them by farthest points); 0 = every valid hypothesis.
    selection_pool: float = 4.0
    # Rejected hypotheses filling the attempts when too few pass: "random" (hypothesis order)
    # or "best" (farthest points among the max(selection_pool, 1) x attempts of lowest alignment
    # loss, as Dexonomy keeps each filter's best half); equal on CPU (70 / 96 both, 6 sizes).
    fill: str = "random"


@dataclass(frozen=True)
class AdmmConfig:
    """ADMM refinement (GraspADMM authors' defaults: K = 50, rho = 1e3, alpha = 2e-4, 10
    substeps, k_f = 500, lambda reset above 2e-2; cdist 1 mm is scene.mjx_object_inflation)."""

    # "admm" (GraspADMM) or "fixed_contact" (Dexonomy's own refinement).
    mode: str = "admm"
    iterations: int = 50
    # Penalty rho; "inf" freezes the object targets, 0 leaves the hand where it started.
    rho: float = 1e3
    step_size: float = 2e-4
    # Object step's metric term: "e" (the paper's Lagrangian) or "e2" (its square).
    objective: str = "e2"
    substeps: int = 10
    spring_k: float = 500.0
    spring_update: str = "substep"  # "step": torques held over the hand step (Dexonomy)
    annealing: bool = True
    lambda_reset: float = 2e-2
    # Reset for contacts on the root body (the palm, moved only by the whole hand); inf = none.
    palm_lambda_reset: float = float("inf")
    # Hand targets this far outside the surface (m); 0 as Dexonomy's code: the fingers press.
    contact_distance: float = 0.0
    # fixed_contact baseline (Dexonomy): springs along normal / tangential, iterations.
    baseline_normal_k: float = 500.0
    baseline_tangential_k: float = 100.0
    baseline_iterations: int = 20
    baseline_tolerance: float = 1e-4
    batch_size: int = 1024
    # GPU filter: deepest MJX hand-object penetration allowed (m); the CPU validation: none.
    gpu_max_penetration: float = 3e-4
    # GPU filter: deepest penetration of the hand's covering spheres into the object surface
    # (mesh tensors); catches deep penetrations MJX's narrow phase dropped or lost.
    gpu_max_sphere_penetration: float = 3e-3
    # GPU filter: largest metric e at the hand points' surface projections (inf = none; 1e-3
    # rejected 6 of the 103 grasps the validation kept on 4 objects).
    gpu_max_metric: float = float("inf")


@dataclass(frozen=True)
class TemplatesConfig:
    """Template bootstrapping (:mod:`mjx_graspadmm.template_library`), as Dexonomy's base
    config (tmpl_upd_mode hybrid, tmpl_max_evo 2, tmpl_max_buf 1024)."""

    # Validated grasps of a type become templates of that type for later object-sizes.
    bootstrap: bool = True
    # A new template's contacts: "orig" (its parent's), "real" (the grasp's own MuJoCo
    # contacts) or "hybrid" (the parent's, each moved onto a real one of its link nearby).
    mode: str = "hybrid"
    # Grasps of templates up to this many generations from an original become templates.
    max_generations: int = 2
    # Templates per type, its original included (FIFO beyond).
    buffer: int = 1024


@dataclass(frozen=True)
class ValidateConfig:
    """Exact CPU MuJoCo validation: Dexonomy's post-filters (contacts within 2 mm, squeeze from
    10 x the QP forces, pregrasp margin 4.5 cm over 20 steps, <= 10 waypoints) and
    DexGraspBench's six-disturbance test (1.0 N for 2.0 s; moved < 5 cm, rotated < 15 deg)."""

    contact_tolerance: float = 2e-3
    disturbance_force: float = 1.0
    disturbance_duration: float = 2.0
    max_translation: float = 0.05
    max_rotation_deg: float = 15.0
    squeeze_gain: float = 10.0
    pregrasp_margin: float = 0.045
    pregrasp_steps: int = 20
    pregrasp_waypoints: int = 10
    workers: int = 0  # 0 = all cores
    # Hand-object and hand-hand penetration deeper than this (m) is rejected (Dexonomy asks for
    # a signed distance >= 0; 0.1 mm absorbs collision-solver noise, reported as PD 0.0).
    penetration_tolerance: float = 1e-4
    # Joint angles may exceed their limits by this much (rad) before the grasp is rejected.
    joint_limit_tolerance: float = 1e-3
    # MuJoCo steps per margin increment while inflating the object for the pregrasp.
    pregrasp_substeps: int = 10
    # MuJoCo steps per waypoint while driving pregrasp -> grasp -> squeeze (peers: 10 x 10).
    approach_steps: int = 10
    approach_waypoints: int = 10
    # The drive from the pregrasp: "straight" (the farthest waypoint straight to the grasp in
    # ``approach_waypoints`` steps, as DexGraspBench drives the one pregrasp pose its files
    # hold: the exported pregrasp, grasp and squeeze are exactly what was judged) or "path"
    # (the computed waypoints far -> near, one target each, as Dexonomy's own evaluator).
    approach: str = "straight"
    # Disturbance: steps between displacement checks (early exit), as the peers (50 x 0.004 s).
    check_every: int = 50
    # A direction also ends once every dof is slower than this (m/s, rad/s) at a check and again
    # rest_confirm_steps later, the object within half the bounds (disturbance.at_rest); 0 = off.
    early_stop_speed: float = 0.01
    rest_confirm_steps: int = 5
    # The QP's e: "clarabel" (float64 interior point, ~1 ms a grasp) or "jax" (batched PG).
    qp_solver: str = "clarabel"
    # qp_solver=jax: Clarabel re-checks values within [threshold / band, threshold * band].
    borderline_band: float = 3.0
    # The QP forces f* the squeeze is built from: "clarabel" (interior point, as Dexonomy's
    # filter: spread over the contacts) or "jax" (the projected-gradient solution that decided e).
    squeeze_forces: str = "clarabel"
    # Contacts (padded) fed to the QP; the nearest ones are kept when a grasp has more.
    max_qp_contacts: int = 24
    # External grasps (peer files): only penetration deeper than this (m) is rejected before
    # the disturbance test, as DexGraspBench's "severe penetration" check.
    external_max_penetration: float = 0.01
    # The MJCF whose collision geometry validation judges on: "" = the hand's own; else a model
    # of the same hand (same joints and bodies), e.g. the MuJoCo Menagerie model of the real
    # hand, so the grasps are free of penetration on it and replay in the peers' evaluators.
    hand_mjcf: str = ""
    # A hand validated on another model than it was refined on (hand_mjcf, or the validation_mjcf
    # of a hand onboarded by ``hand init --capsules``) is first settled on it: this many steps of
    # 10 substeps (Dexonomy's fixed-contact refinement: 20 x 10), springs (admm.spring_k) pulling
    # each hand point settle_press (m) past its object point, the object geoms 1 mm out; 0 = off.
    settle_steps: int = 20
    settle_press: float = 3e-3


@dataclass(frozen=True)
class RunConfig:
    """The pipeline (python -m mjx_graspadmm.run)."""

    # Objects: "builtin", a folder, a glob, or a text file listing paths.
    objects: str = "builtin"
    # Hand: a built-in name ("allegro_right") or "path/to/hand.xml:path/to/spec.yaml".
    hand: str = "allegro_right"
    output: str = "outputs/default"
    seed: int = 0
    devices: int = 0  # 0 = all local accelerators
    log_level: str = "INFO"
    # Name prefixes of the hand's built-in templates ("" = all), a folder of template YAMLs, or
    # "auto": the hand spec's `templates` (Allegro: the paper's 4-fingertip grasps; Shadow: all).
    templates: str = "auto"
    # "auto": the built-in objects on a CPU-only machine run the small demo profile
    # (pipeline.DEMO_PROFILE, recorded in the manifest); everything else runs the config as
    # given. "full": always the config as given (the paper's settings by default).
    scale: str = "auto"
    # Validate object-size i on the CPU while object-size i+1 is initialised and refined.
    overlap: bool = True
    # Progress bar on stderr.
    progress: bool = True
    # Grasp pictures per object-size rendered into <output>/render after the run (0 = none).
    render: int = 4
    # Who draws them: "mujoco" (OpenGL: EGL or OSMesa), "matplotlib" (pure Python, no OpenGL)
    # or "auto" (MuJoCo, else matplotlib when no GL context can be made).
    render_backend: str = "auto"
    # Multi-host: "" = one process; else the jax.distributed coordinator "host:port". Each
    # process takes objects[process_id::num_processes] and writes <output>/shard-<id>-of-<n>;
    # `python -m mjx_graspadmm.merge <output>` joins the shards. num_processes / process_id
    # <= 0 / < 0 are read from JAX_NUM_PROCESSES / JAX_PROCESS_ID.
    coordinator: str = ""
    num_processes: int = 0
    process_id: int = -1


@dataclass(frozen=True)
class Config:
    objects: ObjectConfig = field(default_factory=ObjectConfig)
    quality: QualityConfig = field(default_factory=QualityConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    init: InitConfig = field(default_factory=InitConfig)
    admm: AdmmConfig = field(default_factory=AdmmConfig)
    templates: TemplatesConfig = field(default_factory=TemplatesConfig)
    validate: ValidateConfig = field(default_factory=ValidateConfig)
    run: RunConfig = field(default_factory=RunConfig)


def _section_types(section_cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(section_cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(section_cls)}


def _apply(cfg: Config, updates: Mapping[str, Any], source: str) -> Config:
    if not isinstance(updates, Mapping):
        raise ConfigError(f"{source}: expected a mapping of sections, got {type(updates).__name__}")
    sections = {f.name: f for f in dataclasses.fields(Config)}
    new_sections, changed = {}, []
    for sec_name, values in updates.items():
        if sec_name not in sections:
            raise ConfigError(f"{source}: unknown section {sec_name!r} (known: {sorted(sections)})")
        if values is None:
            continue
        if not isinstance(values, Mapping):
            raise ConfigError(f"{source}: section {sec_name!r} must be a mapping")
        current = new_sections.get(sec_name, getattr(cfg, sec_name))
        types_ = _section_types(type(current))
        changes = {}
        for key, value in values.items():
            if key not in types_:
                raise ConfigError(
                    f"{source}: unknown key {sec_name}.{key} (known: {sorted(types_)})")
            changes[key] = coerce(value, types_[key], f"{source}: {sec_name}.{key}")
            changed.append(f"{sec_name}.{key}")
        new_sections[sec_name] = dataclasses.replace(current, **changes)
    out = dataclasses.replace(cfg, **new_sections)
    check_keys(out, source, changed)
    return out


def parse_override(text: str) -> tuple[str, str, Any]:
    """Parse one ``section.key=value`` override; the value is read as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected section.key=value")
    lhs, rhs = text.split("=", 1)
    parts = lhs.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"override {text!r}: expected section.key=value")
    try:
        value = yaml.safe_load(rhs) if rhs.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc})") from exc
    return parts[0], parts[1], value


def load_config(path: str | os.PathLike | None = None,
                overrides: Sequence[str] = ()) -> Config:
    """Defaults, then the YAML file at ``path`` (if any), then ``section.key=value`` overrides."""
    cfg = Config()
    check_keys(cfg, "defaults")
    sources = []
    if path is not None:
        data = read_yaml(path, ConfigError, "config file") or {}
        cfg = _apply(cfg, data, f"config file {Path(path)}")
        sources.append(f"config file {Path(path)}")
    for text in overrides:
        sec, key, value = parse_override(text)
        cfg = _apply(cfg, {sec: {key: value}}, f"override {text!r}")
    if overrides:
        sources.append("overrides")
    check_relations(cfg, " + ".join(["defaults", *sources]))
    return cfg


def to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    """Plain nested dict (tuples as lists, inf as the string 'inf') for YAML/JSON."""
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, float) and v == float("inf"):
            return "inf"
        return v
    return {s.name: {k: plain(v) for k, v in dataclasses.asdict(getattr(cfg, s.name)).items()}
            for s in dataclasses.fields(cfg)}


def save_config(cfg: Config, path: str | os.PathLike) -> None:
    """Write the effective config as YAML (atomically: :func:`fileio.write_text_atomic`)."""
    write_text_atomic(path, yaml.safe_dump(to_dict(cfg), sort_keys=False))
