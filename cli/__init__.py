"""The `granval` command line: plan, run, settle, stats, drain, snapshot, bench, accuracy, verify, and the make
pipeline's steps after the runs (figure, verdicts, agreement, report, pdf, curtain-*, soft-*, section43-figure)."""
# granval.cli (cli/), the top floor: it calls every floor below and nothing imports it; the pipeline's steps are
# mounted from granval.reports.pipeline. The docstring above is `granval --help`'s description.
from __future__ import annotations

import argparse
import errno
import math
import sys
import warnings
from pathlib import Path

from granval.claim import ClaimError
from granval.limits import MemoryLimitError
from granval.scene import SceneError, load_scene
from granval.schema import INTEGRATORS, TANGENTIAL_MODELS, VARIANTS

# the integrators the external engines have (both step with fix nve/sphere, velocity Verlet): `run --integrator`
# refuses any other for them, where a scene's own [time] integrator = "rk2" runs as Verlet with a note (render.py)
EXTERNAL_INTEGRATORS = dict(liggghts=("verlet",), lammps=("verlet",))


def _plan(args) -> int:
    from granval.effects import effects_of
    from granval.physics import time_step
    scene = load_scene(args.scene, args.preset)
    ts = time_step(scene)
    from granval.studies.cost import plan_lines
    threads = args.threads
    if threads is None:
        import numba
        threads = numba.config.NUMBA_NUM_THREADS   # what a run started now would use
    # work no machine can do is refused as `granval run` refuses it (the frames, the bytes, the dt)
    _check_work(scene, Path("RUN.h5"), args, args.engine)
    _check_sink_engine(scene, args.engine)
    # the cost first: a bad --bench is refused before anything is printed
    cost = plan_lines(scene, engine=args.engine, threads=threads, ranks=args.ranks,
                      bench=Path(args.bench) if args.bench else None, states=Path(args.states))
    cost += _plan_accuracy(scene, args, threads) if args.accuracy else []
    if args.cost_only:
        print("\n".join(cost))
        return 0
    print(f"scene: {args.scene} ({scene.particles.count} particles, {int(scene.particles.fixed.sum())} fixed)")
    for line in effects_of(scene).describe():
        print(f"  {line}")
    if scene.sink is not None:
        print(f"  sink: a free bead whose centre falls below y = {scene.sink.below_y:g} m leaves the run at the next "
              f"list rebuild (parked at y = {scene.box.lo[1]:g} m + R, fixed); from then on it costs nothing, so the "
              "run costs at most what is priced below")
    print(f"  collision time tau (Eq. 17, smallest pair): {ts.collision_time:.6e} s")
    print(f"  dt = tau/N lowered to fit the output interval: {ts.dt:.6e} s "
          f"(N = {ts.collision_time / ts.dt:.2f} >= {scene.time.steps_per_collision:g})")
    print(f"  stability limit of the stiffest contact: {ts.stability_limit:.6e} s "
          f"(dt is {ts.dt / ts.stability_limit:.3f} of it)")
    print(f"  {ts.frames} frames of {ts.steps_per_frame} steps: {ts.total_steps} steps")
    from granval.limits import free_space, human, output_files
    files = output_files(scene, Path("RUN.h5"), engine=args.engine)
    print(f"  output of a {args.engine} run: about {human(sum(b for _, b in files))} at once ("
          + ", ".join(f"{p.name} {human(b)}" for p, b in files) + f"); {human(free_space(Path('.')))} free here")
    from granval.limits import available_memory, human, run_bytes
    available, source = available_memory()
    needed = run_bytes(scene)
    print(f"  memory of a numba run: about {human(needed)} ({needed / scene.particles.count:.0f} B per particle); "
          f"{human(available)} available ({source})")
    if scene.settle is not None:
        import numpy as np

        from granval.physics import rest_frames
        st = scene.settle
        scale = np.sqrt(np.linalg.norm(scene.gravity) * 2.0 * scene.particles.radius[~scene.particles.fixed].mean())
        relative = f" ({st.rest_speed / scale:.2f} sqrt(g D))" if scale > 0 else ""
        print(f"  settle (Section 2.4): until the fastest bead stays below {st.rest_speed:g} m/s{relative} "
              f"for {rest_frames(scene)} frames, at most {st.duration:g} s "
              f"(the cap; a bed not at rest by then stops the run), tangential "
              f"{st.tangential or scene.contact.tangential}")
        if st.cut_from is not None:
            print(f"  the bed: {st.cut_from}'s settled bed (preset {st.cut_preset or 'base'}) cut at y = "
                  f"{st.cut_below_y:g} m, then settled as above; not this scene's own [sample] (see the cost)")
    for line in cost:
        print(line)
    from granval.solver.guards import check_initial_overlaps, impact_warnings
    check_initial_overlaps(scene)
    for text in impact_warnings(scene):
        print(f"  warning: {text}")
    return 0


def _plan_accuracy(scene, args, threads: int) -> list[str]:
    """`plan --accuracy CSV`: the cheapest setting within 5 % for this scene (studies/accuracy.py); a file that is
    not a cheapest-within CSV is refused in one line."""
    from granval.studies.accuracy import accuracy_plan_lines
    try:
        return accuracy_plan_lines(scene, args.accuracy, engine=args.engine, threads=threads, ranks=args.ranks,
                                   bench=args.bench)
    except ValueError as err:
        raise SceneError(str(err)) from None


def _run(args) -> int:
    from granval.overrides import run_attributes, with_angle, with_depth, with_model, with_replica
    from granval.protocol import bed_attrs, open_settled, prepare
    # replica and geometry come before settling: each settles its own bed
    scene = with_angle(with_depth(with_replica(load_scene(args.scene, args.preset), args.replica),
                                  args.depth_diameters), args.angle)
    out = Path(args.out)
    _check_writable(out)
    from granval.solver.guards import check_initial_overlaps, impact_warnings
    from granval.physics import time_step
    time_step(scene)               # an unusable dt is refused before the bed settles
    if args.stiffness is None and args.steps_per_collision is None and args.restitution is None \
            and args.duration is None and args.integrator is None:
        _check_work(scene, out, args, args.engine)   # as is work no machine can do (checked again below)
    if args.engine in EXTERNAL_INTEGRATORS and args.integrator not in (None, *EXTERNAL_INTEGRATORS[args.engine]):
        # an external engine has only its own integrators: refused before the bed settles, not run with another
        raise SceneError(f"--integrator {args.integrator}: engine {args.engine} has "
                         f"{', '.join(EXTERNAL_INTEGRATORS[args.engine])} only (fix nve/sphere); use --integrator "
                         f"{' or '.join(EXTERNAL_INTEGRATORS[args.engine])} or --engine numba")
    if args.engine in EXTERNAL_INTEGRATORS and (args.tangential or scene.contact.tangential) == "staticcap":
        # Eq. 16 capped at sticking is this engine's variant alone: refused before the bed settles
        raise SceneError(f"--tangential staticcap: engine {args.engine} has no such law (Eq. 16 capped at sticking "
                         "is not the paper's discrete model); use static or history, or --engine numba")
    _check_sink_engine(scene, args.engine)   # as is a [sink]: before the bed settles
    if args.engine == "liggghts":
        from granval.liggghts_inputs.runner import find_liggghts, launcher_command
        find_liggghts()            # a missing LIGGGHTS is found before the bed settles
        if args.np > 1:
            launcher_command(args.np, args.launcher)   # so is a bad MPI launcher
    if args.engine == "lammps":
        from granval.lammps_inputs.runner import find_lmp, launcher_command as lammps_launcher
        find_lmp()                 # a missing LAMMPS too
        if args.np > 1:
            lammps_launcher(args.np, args.launcher)
    if scene.settle is not None and not args.settled:
        check_initial_overlaps(scene)   # the bed settles from these particles: a bad packing or an impact
        impact_warnings(scene)          # that would pass through is refused first, not after a moving bed
    # settle once with the slit closed (Section 2.4); both engines then start from the same saved bed
    if args.settled:
        scene, info = open_settled(scene, Path(args.settled), allow_moving=args.allow_moving_bed)
    else:
        scene, info = prepare(scene, Path(args.states) if args.states else out.parent / "states",
                              progress=not args.quiet, allow_moving=args.allow_moving_bed)
    if info and not info["settled_at_rest"]:
        print(f"granval: warning: starting from a bed that is not at rest (fastest particle "
              f"{info['settled_max_speed']:.3g} m/s), as --allow-moving-bed asks; the run records it",
              file=sys.stderr)
    bed = bed_attrs(info)
    # the model overrides come after opening: settling used the [settle] values, so they share the bed
    scene = with_model(scene, tangential=args.tangential, friction=args.friction, restitution=args.restitution,
                       variant=args.variant, stiffness=args.stiffness, steps_per_collision=args.steps_per_collision,
                       duration=args.duration, integrator=args.integrator, settled=info.get("settled_state"))
    # the run's attributes: the bed's facts and the overrides (one structured attribute), in either engine
    attrs = dict(bed, **run_attributes(scene))
    from granval.solver import checkpoint as ckpt
    from granval.solver.engine import SimulationError, run_scene
    time_step(scene)               # a refused dt stops both engines before anything is written
    _check_work(scene, out, args, args.engine)   # so do a dt lowered far below tau/N and a disk that is too small
    if args.engine == "numba":
        from granval.limits import check_run_memory
        check_run_memory(scene)    # as does a run whose arrays would not fit
    check_initial_overlaps(scene)  # so does a bad packing
    fast = impact_warnings(scene)  # and an impact that would pass through (the numba engine warns itself)
    if args.engine in ("liggghts", "lammps"):
        for text in fast:
            print(f"granval: warning: {text}", file=sys.stderr)
    if args.engine == "numba":
        _watch_rate(scene, out)    # after its first minute a run says if it runs 3x off the plan's time
        try:
            meta = run_scene(scene, out, progress=not args.quiet, scene_path=str(args.scene),
                             checkpoint_frames=args.checkpoint_frames, checkpoint_seconds=args.checkpoint_seconds,
                             resume=not args.fresh, attrs=attrs)
        except SimulationError as err:
            print(f"granval: the simulation failed: {err}", file=sys.stderr)
            return 3
        except OSError as err:
            return _write_failed(out, err, ckpt.checkpoint_path(out))
    else:
        # the external engines share one runner (granval/external.py) and so one call
        if args.engine == "lammps":
            from granval.lammps_inputs.runner import restart_folder, run_lammps as run_external
        else:
            from granval.liggghts_inputs.runner import restart_folder, run_liggghts as run_external
        try:
            meta = run_external(scene, out, progress=not args.quiet, scene_path=str(args.scene), ranks=args.np,
                                checkpoint_frames=args.checkpoint_frames, checkpoint_seconds=args.checkpoint_seconds,
                                resume=not args.fresh, attrs=attrs, launcher=args.launcher)
        except OSError as err:
            return _write_failed(out, err, restart_folder(out))
    print(f"wrote {out}: {meta['steps']} steps in {meta['run_seconds']:.2f} s "
          f"({meta['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s; compile and set-up "
          f"{meta['compile_seconds']:.2f} s more)")
    if "sink_removed" in meta:
        planned = meta["steps"] * scene.particles.count
        free = int((~scene.particles.fixed).sum())
        print(f"  the sink removed {meta['sink_removed']} of {free} free beads; the free beads took "
              f"{meta['sink_free_particle_steps']:.3e} particle-steps of the {planned:.3e} priced")
    return 0


def _settle(args) -> int:
    """Settle a scene's bed (Section 2.4) into one state file, for `granval run --settled` (the make pipeline)."""
    from granval.overrides import with_angle, with_depth, with_replica
    from granval.protocol import settle_to
    scene = with_angle(with_depth(with_replica(load_scene(args.scene, args.preset), args.replica),
                                  args.depth_diameters), args.angle)
    if scene.settle is None:
        raise SceneError(f"{args.scene}: the scene has no [settle] stage")
    out = Path(args.out)
    _check_writable(out)
    state = settle_to(scene, out, progress=not args.quiet, allow_moving=args.allow_moving_bed,
                      states=Path(args.states) if args.states else None)
    print(f"wrote {out}: {'at rest' if state['rested'] else 'NOT at rest'} after {state['time']:.3f} s "
          f"(fastest particle {state['max_speed']:.2e} m/s; {state.get('quenches', 0)} quenches)")
    return 0


def _stats(args) -> int:
    """Channel-flow profiles of a run (Section 3.3) to CSV, or with --curtain the 2 D x 10 D grid of Section 4.1,
    and the mass flow rate through the slit plane. The y window, slit plane, start time and depth are the run's
    own (the scene stored in it: [statistics], the glass walls); options override them."""
    from granval.comparison.blocks import blocks_for
    from granval.comparison.flow import mass_flow_rate
    from granval.comparison.from_scene import settings_of
    from granval.comparison.profiles import channel_profile, curtain_profile, profile_path, write_profile
    from granval.overrides import scene_of_run
    from granval.trajectory import read_trajectory
    if args.json:
        from granval.reports.pipeline import _step, stats
        return _step(stats)(argparse.Namespace(run=args.run, preset=args.preset, out=args.json))
    try:
        traj = read_trajectory(args.run)
        s = settings_of(traj, scene_of_run(traj.attrs), y_window=args.y_window, slit_y=args.slit_y,
                        t_start=args.t_start, depth=args.depth)
        blocks = args.blocks or blocks_for(int(round((traj.time[-1] - s.t_start) * 30.0)))
        taken = ", ".join(f"{name} from {where}" for name, where in s.sources.items() if where != "option")
        if taken:
            print(f"from the run's scene: {taken}")
        if args.curtain:
            table = curtain_profile(traj, y_range=s.y_window, x_range=s.x_range, depth=s.depth, t_start=s.t_start,
                                    n_blocks=blocks)
            bins = f"{len(table)} bins 2 D x 10 D (rows from the top of the y window)"
        else:
            table = channel_profile(traj, y_window=s.y_window, bin_width_diameters=args.bin_width_diameters,
                                    x_range=s.x_range, depth=s.depth, t_start=s.t_start, n_blocks=blocks)
            bins = f"{len(table)} bins {args.bin_width_diameters:g} D wide"
        window = f"y {s.y_window[0]:g} to {s.y_window[1]:g} m" if s.y_window else "the whole height"
        out = write_profile(table, args.out or profile_path(args.run))
        print(f"wrote {out}: {bins} over {window} from t = {s.t_start:g} s (D = {table.attrs['D']:.4g} m, depth "
              f"{table.attrs['depth']:.4g} m), {int(table['n'].sum())} velocity samples")
        if s.slit_y is not None:
            flow = mass_flow_rate(traj, s.slit_y, t_start=s.t_start, n_blocks=blocks)
            print(f"mass flow rate through y = {s.slit_y:g} m: {flow.rate:.6g} +- {flow.err:.2g} kg/s "
                  f"({flow.crossings} passages in {flow.duration:.4g} s)")
    except (OSError, ValueError) as err:
        print(f"granval: error: {_os_error(err) if isinstance(err, OSError) else err}", file=sys.stderr)
        return 2
    return 0


def _drain(args) -> int:
    """Mass flow rate against bed height of a draining-hopper run (Section 3.2): plateau, critical height,
    Beverloo band; writes RUN.drain.csv, RUN.drain.json (the result, for the reports) and RUN.drain.png next to
    the run (or into --out-dir)."""
    import json

    import numpy as np

    from granval.comparison.drain import (BEVERLOO_C, BEVERLOO_K, PAPER_A, drain_analysis, drain_figure, drain_geometry,
                                          drain_summary, expected_rates)
    from granval.overrides import scene_of_run
    from granval.trajectory import read_trajectory
    try:
        traj = read_trajectory(args.run)
        scene = scene_of_run(traj.attrs, args.preset)
        if scene is None:
            raise ValueError(f"{args.run}: the run stores no scene: nothing says where the slit is")
        if scene.hopper is None:
            raise ValueError(f"{args.run}: the scene has no [hopper]: nothing drains through a slit")
        floor, section = drain_geometry(scene)
        result = drain_analysis(traj, scene.hopper.y, cross_section=section, floor=floor, window=args.window,
                                t_start=args.t_start, tolerance=args.tolerance)
        band, paper = expected_rates(scene, float(2 * np.mean(traj.radius[~traj.fixed])))
        run = Path(args.run)
        folder = Path(args.out_dir) if args.out_dir else run.parent
        folder.mkdir(parents=True, exist_ok=True)
        from granval.integrity import written_whole
        with written_whole(folder / f"{run.stem}.drain.csv") as partial:
            result.history.to_csv(partial, index=False, float_format="%.9g")
        summary = drain_summary(result, band=band, paper_rate=paper, angle=scene.hopper.angle, run=str(run),
                                scene_name=Path(str(traj.attrs.get("scene_path") or run.stem.split(".")[0])).stem)
        # the hopper drained, so that a report sets its H_c only beside a bed in the same hopper
        summary.update(half_width=scene.hopper.half_width, slit=scene.hopper.slit)
        with written_whole(folder / f"{run.stem}.drain.json") as partial:
            Path(partial).write_text(json.dumps(summary, indent=1) + "\n")
        drain_figure(result, band=band, paper_rate=paper,
                     title=f"{run.stem}: mass flow rate against bed height (Section 3.2)",
                     out=folder / f"{run.stem}.drain.png")
        inside = band[0] <= result.plateau_rate <= band[1]
        print(f"plateau mass flow rate {result.plateau_rate:.4g} +- {result.plateau_err:.2g} kg/s above the "
              f"critical height {result.critical_height:.3f} m (the bed's surface, half its bulk volume fraction; "
              f"the bead tops' 0.99 quantile {result.critical_top:.3f} m), slope {result.slope:.3g} kg/s per m there")
        print(f"Beverloo slot rate {band[0]:.4g}-{band[1]:.4g} kg/s (C {BEVERLOO_C[0]}-{BEVERLOO_C[1]}, "
              f"k {BEVERLOO_K[0]}-{BEVERLOO_K[1]}): the plateau is {'inside' if inside else 'outside'} the band "
              f"({result.plateau_rate / band[1]:.2f} x its top)")
        if paper is not None:
            print(f"the paper's DEM (Eq. 19, A = {PAPER_A} kg/s) at alpha = {scene.hopper.angle:g} deg: {paper:.4g} "
                  f"kg/s; the plateau is {100 * (result.plateau_rate / paper - 1):+.1f} % from it")
        print(f"wrote {folder / (run.stem + '.drain.csv')}, {folder / (run.stem + '.drain.json')} and "
              f"{folder / (run.stem + '.drain.png')}")
    except (OSError, ValueError) as err:
        print(f"granval: error: {_os_error(err) if isinstance(err, OSError) else err}", file=sys.stderr)
        return 2
    return 0


def _snapshot(args) -> int:
    """Side and top view of one frame (or with --strip N, side views of N frames): particles to scale coloured by
    speed, the scene's walls, plates, slit, drag zone and statistics window outlined (granval.reports.snapshot)."""
    from granval.reports.snapshot import frame_strip, snapshot
    try:
        if args.strip:
            out = frame_strip(args.run, args.out, count=args.strip, y_range=args.y_range)
        else:
            out = snapshot(args.run, args.out, frame=args.frame, y_range=args.y_range)
    except (OSError, ValueError) as err:
        print(f"granval: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


def _bench(args) -> int:
    """Throughput of every engine on the bench scenes, effect costs, compile time, memory (granval.studies.bench)."""
    from granval.studies.bench import run_bench
    run_bench(quick=args.quick, out=Path(args.out) if args.out else None, cache=Path(args.states),
              steps=args.steps, repeats=args.repeats, liggghts=not args.numba_only,
              lammps=not (args.numba_only or args.no_lammps))
    return 0


def _accuracy(args) -> int:
    """Error against wall time over N, k_n, integrator and friction model (granval.studies.accuracy, Fig. 10 + cost)."""
    from granval.studies.accuracy import from_csv, run_study
    if args.from_csv:
        try:
            from_csv(Path(args.from_csv), quick=args.quick, out_dir=Path(args.out_dir))
        except ValueError as err:   # not a study's CSV, or a study without its reference run
            print(f"granval: error: {err}", file=sys.stderr)
            return 2
        return 0
    run_study(quick=args.quick, out_dir=Path(args.out_dir), cache=Path(args.states))
    return 0


def _os_error(err: OSError) -> str:
    """One line for an OSError: a full disk or a file-size limit said as such (h5py's own text kept short)."""
    text = " ".join(str(err).split())
    if err.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT) or "errno = 27" in text or "errno = 28" in text:
        return f"{text} (the disk is full or a file-size limit was reached)"
    return text


def _write_failed(out: Path, err: OSError, kept: Path) -> int:
    resume = f"; {kept} is intact: run the same command again to resume" if kept.exists() else ""
    earlier = f"; the earlier {out} is untouched" if out.exists() else ""
    print(f"granval: error: writing {out} failed: {_os_error(err)}{earlier}{resume}", file=sys.stderr)
    return 2


def _verify(args) -> int:
    """Chung & Ooi (2011) tests 1-6 against the linear model's closed forms, every engine (granval.studies.verify),
    and the grazing wall-impact sweep in every engine (granval.studies.grazing: energy gained is named, not failed)."""
    from granval.studies.grazing import RUNS, run_grazing
    from granval.studies.verify import run_verify
    runs = [r for r in RUNS if r[0] == "numba" or not args.numba_only]
    if args.grazing_only:
        run_grazing(Path(args.out_dir), runs=runs)
        return 0
    bad = run_verify(Path(args.out_dir), n=args.n, psi_count=args.points, liggghts=not args.numba_only,
                     lammps=not args.numba_only)
    run_grazing(Path(args.out_dir), runs=runs)
    for line in bad:
        print(f"granval: off the closed form: {line}", file=sys.stderr)
    return 1 if bad else 0


def _matrix(args) -> int:
    """The run matrix of a preset (granval/matrix.py): its runs and commands, or the makefile the Makefile includes."""
    from granval.integrity import written_whole
    from granval.matrix import load, make_rules
    x = load(args.matrix).expand(args.preset, replicas=args.replicas, curtain_tag=args.curtain_tag)
    if args.what == "left":
        return _matrix_left(x, args)
    if args.what == "runs":
        for run in x.runs.values():
            print(" ".join(run.command(ranks=args.np)))
        return 0
    made_with = " ".join([f"--preset {args.preset}"] + ([f"--replicas {' '.join(map(str, args.replicas))}"]
                                                        if args.replicas else [])
                         + ([f"--curtain-tag {args.curtain_tag}"] if args.curtain_tag else [])
                         + ([f"--matrix {args.matrix}"] if args.matrix else []))
    text = make_rules(x, made_with)
    if not args.out:
        print(text, end="")
        return 0
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with written_whole(args.out, per_process=True) as partial:   # two makes may write it at once
        Path(partial).write_text(text)
    return 0


def _matrix_left(x, args) -> int:
    """`granval matrix left`: each run and bed of the preset, done, partial or not started in its runs folder, and
    the particle-steps and hours left at plan's rates (granval.studies.left); with --csv the table too."""
    from granval.studies.left import left, lines, machine_cores, write_csv
    if args.np < 1:
        raise SceneError(f"--np {args.np}: the number of MPI ranks must be >= 1")
    table = left(x, Path(args.runs_dir or f"runs/{args.preset}"), bench=Path(args.bench) if args.bench else None,
                 threads=args.threads, ranks=args.np)
    print("\n".join(lines(table, machine_cores())))
    if args.csv:
        write_csv(table, Path(args.csv))
        print(f"wrote {args.csv}")
    return 0


def _outputs(args) -> list[Path]:
    """The files a command writes that it names (--out, --json): claimed before its work starts."""
    return [Path(value) for value in (getattr(args, "out", None), getattr(args, "json", None))
            if isinstance(value, str) and value and not Path(value).is_dir()]


def _check_writable(out: Path):
    parent = out.parent if str(out.parent) else Path(".")
    if out.is_dir():
        raise SceneError(f"--out {out}: is a folder; give a file name such as RUN.h5")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = parent / f".{out.name}.probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise SceneError(f"--out {out}: cannot write there ({err.strerror})") from None


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block): `granval run: error: argument --np: ...`, exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(kind, lo=None, lo_open=False, hi=None, hi_open=False):
    """An argparse type: a finite int or float within [lo, hi] (open ends where asked); NaN and inf refused."""
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    allowed = "a whole number" if kind is int else "a finite number"
    if lo is not None or hi is not None:
        allowed += f" in {left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"

    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {allowed}") from None
        ok = math.isfinite(value) and (lo is None or (value > lo if lo_open else value >= lo)) and \
            (hi is None or (value < hi if hi_open else value <= hi))
        if not ok:
            raise argparse.ArgumentTypeError(f"{text!r} is not {allowed}")
        return value
    return convert


FINITE = _number(float)
POSITIVE = _number(float, lo=0.0, lo_open=True)
NONNEGATIVE = _number(float, lo=0.0)
ANGLE = _number(float, lo=0.0, lo_open=True, hi=90.0, hi_open=True)
RESTITUTION = _number(float, lo=0.0, lo_open=True, hi=1.0)
FRACTION = _number(float, lo=0.0, lo_open=True, hi=1.0, hi_open=True)


def _watch_rate(scene, out: Path):
    """Hold a Numba run to its plan (studies/cost.py, watch_rate): its progress is the frame log's length."""
    import os

    import numba

    from granval.limits import LOG_BEAD_FRAME, LOG_FRAME
    from granval.physics import time_step
    from granval.studies.cost import run_seconds, watch_rate
    try:
        planned = run_seconds(scene, engine="numba", threads=numba.config.NUMBA_NUM_THREADS)
    except SceneError:             # a default bench CSV that is not one: no plan to hold the run to
        return None
    after = float(os.environ.get("GRANVAL_RATE_CHECK_AFTER", 60.0))   # tests: a shorter first minute
    log, record = out.with_name(out.name + ".frames"), int(LOG_FRAME + LOG_BEAD_FRAME * scene.particles.count)

    def progress():
        try:
            return log.stat().st_size // record
        except FileNotFoundError:
            return None
    return watch_rate(progress, planned, time_step(scene).frames + 1, after=after,
                      say=lambda line: print(line, file=sys.stderr))


def _work_options(parser):
    """The checks of a run's work before it starts (granval/limits.py, check_work), and how to skip them."""
    parser.add_argument("--allow-small-dt", action="store_true",
                        help="run even if [time] output_interval forces dt more than 10x below tau/N")
    parser.add_argument("--no-disk-check", action="store_true",
                        help="run even if the output and scratch files would not fit the free disk space")


def _check_sink_engine(scene, engine: str):
    """A [sink] is the Numba engine's alone (solver/sink.py): another engine is refused in one line."""
    if scene.sink is not None and engine != "numba":
        raise SceneError(f"{scene.source}: [sink] below_y = {scene.sink.below_y!r}: engine {engine} has no sink "
                         "(free beads below it leaving the run is the Numba engine's alone); remove [sink], or "
                         "--engine numba")


def _check_work(scene, out: Path, args, engine: str):
    from granval.limits import check_work
    checkpointing = bool(getattr(args, "checkpoint_frames", 0)) or bool(getattr(args, "checkpoint_seconds", 60.0))
    check_work(scene, out, engine=engine, checkpointing=checkpointing, allow_small_dt=args.allow_small_dt,
               disk_check=not args.no_disk_check)


def _bed_options(parser):
    """The scene and the options that choose its bed, shared by `run` and `settle` (a run's bed is settled so)."""
    parser.add_argument("scene")
    parser.add_argument("--preset", help="a [presets.NAME] of the scene (e.g. ci, quick, paper)")
    parser.add_argument("--angle", type=ANGLE, metavar="ALPHA", help="override [hopper] angle, degrees (own bed)")
    parser.add_argument("--depth-diameters", type=POSITIVE, metavar="K",
                        help="set a periodic depth (z) to K mean diameters; box, plates, sample count scale (own bed)")
    parser.add_argument("--replica", type=_number(int, lo=1), metavar="K",
                        help="independent replica K = 1, 2, ...: [sample] seed + K - 1 (own bed)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--allow-moving-bed", action="store_true",
                        help="go on even if the settled bed is not at rest by the [settle] cap (recorded)")


def main(argv=None) -> int:
    parser = _Parser(prog="granval", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    plan = sub.add_parser("plan", help="print the effects a scene switches on, the dt it will use and the run's "
                                       "cost: particle-steps and time on this machine (from the bench)")
    plan.add_argument("scene")
    plan.add_argument("--preset", help="a [presets.NAME] of the scene (e.g. ci, quick, paper)")
    plan.add_argument("--engine", choices=["numba", "liggghts", "lammps"], default="numba",
                      help="the engine of the run")
    plan.add_argument("--threads", type=_number(int, lo=1),
                      help="Numba threads (the run; the settling always; default: NUMBA_NUM_THREADS)")
    plan.add_argument("--ranks", type=_number(int, lo=1), default=1,
                      help="LIGGGHTS' or LAMMPS' MPI ranks (--np of the run)")
    plan.add_argument("--bench", metavar="BENCH.csv",
                      help="measured rates of granval bench (default reports/build/bench.csv if it exists, else a "
                           "nominal rate, labelled so)")
    plan.add_argument("--states", default="states", help="folder of settled beds a bed cut from another scene's "
                      "([settle] cut_from) is looked for in (default: states/, a run's beside --out RUN.h5)")
    plan.add_argument("--cost-only", action="store_true", help="print only the cost (make paper prints it first)")
    plan.add_argument("--accuracy", metavar="CHEAPEST.csv", help="cheapest-within-5.csv (make softening "
                      "PRESET=flow): print the cheapest k_n and N within 5 %% and its hours per simulated second")
    _work_options(plan)
    plan.set_defaults(func=_plan)
    run = sub.add_parser("run", help="run a scene in one engine and write an H5MD trajectory")
    _bed_options(run)
    run.add_argument("--engine", choices=["numba", "liggghts", "lammps"], default="numba")
    run.add_argument("--out", required=True, help="trajectory file to write (HDF5, H5MD layout)")
    run.add_argument("--np", type=_number(int, lo=1), default=1,
                     help="MPI ranks for LIGGGHTS (under the launcher; the deck's processors grid balances the beads)")
    run.add_argument("--launcher", metavar="TEMPLATE",
                     help="MPI launcher for --np > 1, {ranks} for the rank count (default: $GRANVAL_MPI_LAUNCHER, "
                          "else 'mpirun --allow-run-as-root -np {ranks}'; in a cluster allocation 'srun -n {ranks}')")
    run.add_argument("--checkpoint-seconds", type=NONNEGATIVE, default=60.0, metavar="T",
                     help="checkpoint every T s of wall time (default 60; 0: only --checkpoint-frames); liggghts: a "
                          "restart file every T s at a nominal 5 M particle-steps/s per rank")
    run.add_argument("--checkpoint-frames", type=_number(int, lo=0), default=0, metavar="K",
                     help="also checkpoint every K stored frames (default 0 = off); liggghts: a restart file "
                          "every K frames instead")
    _work_options(run)
    run.add_argument("--fresh", action="store_true",
                     help="start over even if a checkpoint (liggghts: restart file) of this scene exists (default: "
                          "resume from it)")
    run.add_argument("--states", help="folder of settled beds (default: states/ next to --out)")
    run.add_argument("--settled", metavar="STATE.h5", help="start from this bed (from granval settle) instead")
    run.add_argument("--tangential", choices=TANGENTIAL_MODELS, help="override [contact] tangential")
    run.add_argument("--friction", type=NONNEGATIVE, metavar="MU", help="override [material] friction")
    run.add_argument("--restitution", type=RESTITUTION, metavar="E", help="override [material] restitution")
    run.add_argument("--variant", choices=VARIANTS,
                     help="override [contact] variant (the law set)")
    run.add_argument("--stiffness", type=POSITIVE, metavar="KN",
                     help="override [contact] normal_stiffness k_n, N/m, k_t scaled with it (the scene's k_t/k_n, "
                          "2/7 by default; after settling: dt = tau/N again)")
    run.add_argument("--steps-per-collision", type=_number(float, lo=4.0), metavar="N",
                     help="override [time] steps_per_collision N (dt = tau/N, Eq. 17)")
    run.add_argument("--duration", type=POSITIVE, metavar="T", help="override [time] duration: seconds after opening")
    run.add_argument("--integrator", choices=INTEGRATORS,
                     help="override [time] integrator: velocity Verlet or the paper's RK2 (Heun); numba only, "
                          "LIGGGHTS and LAMMPS have verlet alone")
    run.set_defaults(func=_run)
    settle = sub.add_parser("settle", help="settle a scene's bed with the slit closed and save it (Section 2.4)")
    _bed_options(settle)
    settle.add_argument("--out", required=True, help="state file to write (HDF5)")
    settle.add_argument("--states", help="folder of settled beds where a bed cut from another scene's ([settle] "
                        "cut_from) finds or leaves that one (default: states/ next to --out)")
    settle.set_defaults(func=_settle)
    stats = sub.add_parser("stats", help="bin statistics of a run (velocity profiles, volume fraction) to CSV")
    stats.add_argument("run", help="trajectory file (H5MD) written by either engine")
    stats.add_argument("--out", help="profile CSV to write (default: RUN.profiles.csv next to the run)")
    stats.add_argument("--y-window", nargs=2, type=FINITE, metavar=("LO", "HI"), help="y range of the bins, m (default: the scene's [statistics] y_window)")
    stats.add_argument("--slit-y", type=FINITE, metavar="Y", help="mass flow rate through y = Y, m (default: the scene's [statistics] slit_y)")
    stats.add_argument("--bin-width-diameters", type=POSITIVE, default=1.5, help="bin width in mean diameters D")
    stats.add_argument("--curtain", action="store_true",
                       help="the curtain's grid of 2 D x 10 D bins over x and the y window (Section 4.1)")
    stats.add_argument("--depth", type=POSITIVE, help="domain depth along z for the volume fraction, m (default: between the glass walls, else the box)")
    stats.add_argument("--t-start", type=NONNEGATIVE,
                       help="skip the start-up transient before this time, s (default: the scene's [statistics] start)")
    stats.add_argument("--blocks", type=_number(int, lo=2),
                       help="blocks for the block-averaging uncertainty (default 10, fewer for short runs)")
    stats.add_argument("--json", metavar="STATS.json",
                       help="instead: the statistics the pipeline compares (profile, flow rate, the six quantities "
                            "with their errors, run facts) to JSON, as `make appendix-a` takes them")
    stats.add_argument("--preset", default="", help="with --json: the preset the run used (recorded)")
    stats.set_defaults(func=_stats)
    drain = sub.add_parser("drain", help="draining hopper: mass flow rate against bed height, critical height")
    drain.add_argument("run", help="trajectory of a hopper_drain run (H5MD)")
    drain.add_argument("--preset", help="the preset the run used (default: the one stored in the run)")
    drain.add_argument("--window", type=POSITIVE, default=0.2, help="time window per rate sample, s (default 0.2)")
    drain.add_argument("--t-start", type=NONNEGATIVE, default=0.2, help="skip the opening transient, s (default 0.2)")
    drain.add_argument("--tolerance", type=FRACTION, default=0.05, help="plateau band, relative (default 0.05)")
    drain.add_argument("--out-dir", help="folder for RUN.drain.csv and RUN.drain.png (default: next to the run)")
    drain.set_defaults(func=_drain)
    snap = sub.add_parser("snapshot", help="a picture of a run's scene: side (x-y) and top (x-z) view of a frame")
    snap.add_argument("run", help="trajectory file (H5MD) written by either engine")
    snap.add_argument("--out", required=True, help="PNG to write")
    snap.add_argument("--frame", type=int, default=-1, help="frame index, negative from the end (default: the last)")
    snap.add_argument("--strip", type=_number(int, lo=1), metavar="N", help="instead: side views of N frames spread over the run")
    snap.add_argument("--y-range", nargs=2, type=FINITE, metavar=("LO", "HI"), help="draw only this y range, m")
    snap.set_defaults(func=_snapshot)
    bench = sub.add_parser("bench", help="particle-steps/s of both engines on the bench scenes, effect costs")
    bench.add_argument("--out", metavar="BENCH.csv", help="write one row per measurement")
    bench.add_argument("--quick", action="store_true", help="a small, fast version (1,000 particles, few steps)")
    bench.add_argument("--steps", type=_number(int, lo=1), help="steps per measurement (default 2000; quick 200)")
    bench.add_argument("--repeats", type=_number(int, lo=1), help="measurements per number, the median is kept (default 3)")
    bench.add_argument("--numba-only", action="store_true", help="skip LIGGGHTS and LAMMPS")
    bench.add_argument("--no-lammps", action="store_true", help="skip LAMMPS")
    bench.add_argument("--states", default="runs/bench/states", help="folder of the cached settled bench bed")
    bench.set_defaults(func=_bench)
    accuracy = sub.add_parser("accuracy", help="accuracy vs cost: N, k_n, integrator, friction model (Fig. 10)")
    accuracy.add_argument("--quick", action="store_true", help="a few-minute version of the sweep")
    accuracy.add_argument("--out-dir", default="reports/build", help="accuracy.csv and accuracy.png go here")
    accuracy.add_argument("--states", default="runs/accuracy/states", help="folder of the cached settled bed")
    accuracy.add_argument("--from-csv", metavar="ACCURACY.csv", help="errors and figure again from a saved study")
    accuracy.set_defaults(func=_accuracy)
    verify = sub.add_parser("verify", help="Chung & Ooi impact tests 1-6 against the closed forms, every engine")
    verify.add_argument("--out-dir", default="reports/build/verify", help="oblique.csv, normal.csv and figures")
    verify.add_argument("--n", type=float, default=50.0, help="steps per contact (default 50)")
    verify.add_argument("--points", type=int, default=9, help="impacts per sweep (default 9)")
    verify.add_argument("--numba-only", action="store_true", help="skip the LIGGGHTS and LAMMPS points")
    verify.add_argument("--grazing-only", action="store_true",
                        help="only the grazing wall-impact sweep (grazing.csv, grazing.png; every engine)")
    verify.set_defaults(func=_verify)
    matrix = sub.add_parser("matrix", help="the run matrix of a preset: its runs' commands, the pipeline's make "
                                           "rules, or what its runs folder has done and what is left")
    matrix.add_argument("what", choices=["runs", "make", "left"], help="runs: one command line per run; make: the "
                        "makefile; left: each run done, partial or not started, and the hours left")
    matrix.add_argument("--preset", default="ci")
    matrix.add_argument("--matrix", help="the matrix file (default: granval/matrix.toml)")
    matrix.add_argument("--replicas", type=int, nargs="+", help="the Appendix A replicas instead of the file's")
    matrix.add_argument("--curtain-tag", help="the curtain run's tag instead of the file's")
    matrix.add_argument("--np", type=int, default=1, help="runs: LIGGGHTS' MPI ranks; left: LIGGGHTS' and LAMMPS'")
    matrix.add_argument("--out", help="make: write the makefile here (whole, or not at all)")
    matrix.add_argument("--runs-dir", metavar="DIR", help="left: the preset's runs folder (default runs/<preset>)")
    matrix.add_argument("--bench", metavar="BENCH.csv", help="left: measured rates of granval bench (default as "
                        "plan's: reports/build/bench.csv if it exists, else a nominal rate, labelled so)")
    matrix.add_argument("--threads", type=_number(int, lo=1), default=1,
                        help="left: Numba threads per run (default 1, the Makefile's)")
    matrix.add_argument("--csv", metavar="LEFT.csv", help="left: also write the table here")
    matrix.set_defaults(func=_matrix)
    # the make pipeline's steps after the runs (figures, verdicts, reports; reports/pipeline.py): one command line
    from granval.reports.pipeline import add_steps
    add_steps(sub, skip=("stats",))
    args = parser.parse_args(argv)
    # warnings (e.g. a contact stretched beyond the linear law) as one plain line, not a source location
    warnings.formatwarning = lambda message, category, *rest, **kw: f"granval: warning: {message}\n"
    try:
        from granval.claim import claimed
        with claimed(*_outputs(args), where_writable=True):   # one writer per output: a second is refused here
            return args.func(args)
    except ClaimError as err:
        print(f"granval: error: {err}", file=sys.stderr)
        return 2
    except (SceneError, MemoryLimitError) as err:
        # one line, always: LIGGGHTS' ERROR lines joined after the reason
        print(f"granval: error: {'; '.join(line.strip() for line in str(err).splitlines() if line.strip())}",
              file=sys.stderr)
        return 2
    except OSError as err:   # an output that cannot be written (settled beds, profiles, figures)
        print(f"granval: error: {_os_error(err)}; nothing written before was changed", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"granval: interrupted{': ' + str(err) if str(err) else ''}", file=sys.stderr)
        return 130

