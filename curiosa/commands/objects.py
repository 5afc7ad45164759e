"""``curiosa learn-objects`` (the on-line loop of Fig. 9) and ``curiosa bench objects``."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated

import numpy as np
import typer


def _frames_from_images(folder: Path) -> Iterator[tuple[str, str, np.ndarray]]:
    from ..errors import ImageError
    from ..io import list_images, load_image

    for path in list_images([folder]):
        try:
            img = load_image(path)
        except ImageError as exc:
            typer.secho(f"skipped: {exc}", fg=typer.colors.YELLOW, err=True)
            continue
        yield path.name, str(path), img


def _frames_from_capture(cap, name: str, every: int, live: bool
                         ) -> Iterator[tuple[str, str, np.ndarray]]:
    import cv2

    k = -1
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            k += 1
            if k % every:
                continue
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            fid = f"{name}@{time.time():.3f}" if live else f"{name}#{k:06d}"
            yield fid, name, np.ascontiguousarray(rgb)
    finally:
        cap.release()


def learn_objects_command(
    memory: Annotated[Path, typer.Option("--memory", "-m", help="Long-term memory file "
                                          "(SQLite; created when absent, continued when it "
                                          "exists).", show_default=False)],
    images: Annotated[Path | None, typer.Option("--images", help="Folder of images, "
                                                "taken in name order.")] = None,
    video: Annotated[Path | None, typer.Option("--video", help="Video file.")] = None,
    camera: Annotated[int | None, typer.Option("--camera", help="Camera index "
                                               "(cv2.VideoCapture).")] = None,
    sim: Annotated[int | None, typer.Option("--sim", help="The simulator: a tutor shows N "
                                            "objects on a table, each turned through 18 "
                                            "views, to the simulated robot.")] = None,
    sim_photos: Annotated[Path, typer.Option(help="--sim: photographs that wrap the "
                                             "objects and paper the room.")] = Path(
        "../shared/data/saliency/ECSSD/images"),
    seed: Annotated[int, typer.Option(help="--sim: the objects, the room and the "
                                      "viewpoints.")] = 0,
    out: Annotated[Path | None, typer.Option("--out", "-o", help="Folder for the HTML "
                                             "gallery of groups (default: MEMORY.gallery/).")
                   ] = None,
    min_members: Annotated[int, typer.Option("--min-members", "-n", help="Train a "
                                             "detector for a group once it has N "
                                             "fragments.")] = 5,
    method: Annotated[str, typer.Option(help="Keypoints: 'sift', 'lite' (about half of "
                                             "SIFT's CPU) or 'orb'.")] = "sift",
    p: Annotated[float, typer.Option("--p", help="Visual attention scale.")] = 0.4,
    config: Annotated[str | None, typer.Option(
        help="Perception parameters: 'robot-mbd' (objects anywhere in view; the default "
        "for images, video and camera), 'robot' (without the boundary-connectivity factor, "
        "the split and the compact cores), 'tabletop' ('default' with sprawling fragments "
        "cut to their compact cores: the default for --sim, where the robot looks at "
        "objects on a table; measured best there), 'default' (tuned on photographs) or "
        "'thesis'.",
        show_default=False)] = None,
    t_chroma: Annotated[float | None, typer.Option(
        help="Grouping: largest chromaticity distance (0-1] at which a fragment may join a "
        "group. Default: 0.25 with 'robot-mbd' (measured on cluttered composites, 108 "
        "frames per object; with 18, 0.35 gets more objects a detector), the thesis's "
        "0.35 otherwise. Taken when the memory is created; a memory keeps its own.",
        show_default=False)] = None,
    t_area: Annotated[float | None, typer.Option(
        help="Grouping: largest ratio (> 1) between a fragment's area and its group's "
        "median at which it may join. Default: 2 with 'robot-mbd' (parts of an object "
        "then stay out of its whole views' groups), the thesis's 10 otherwise. Taken when "
        "the memory is created; a memory keeps its own.", show_default=False)] = None,
    every: Annotated[int, typer.Option(help="Video/camera: use every k-th frame.")] = 1,
    max_frames: Annotated[int | None, typer.Option(help="Stop after this many new "
                                                   "frames.")] = None,
    budget_ms: Annotated[float, typer.Option(help="Per-frame time budget of direct "
                                             "detection (ms).")] = 33.0,
    cascade: Annotated[bool, typer.Option(help="Also train a Viola-Jones cascade for the "
                                          "groups that get a detector, one per set of "
                                          "linked groups (--cascade-link; up to about a "
                                          "minute each), and run the learned cascades "
                                          "on every frame.")] = False,
    cascade_neighbours: Annotated[int, typer.Option(
        help="--cascade: a cascade's window counts when more than this many raw windows "
        "group around it (OpenCV's minNeighbors). Higher is stricter: on the simulator "
        "(the default stages and colours) 3 / 12 / 24 detect 46 / 46 / 44 % at 0.20 / "
        "0.14 / 0.13 % false positives.")] = 3,
    cascade_max_colour: Annotated[float, typer.Option(
        help="--cascade: drop a window whose colours are farther than this from its "
        "object's (chromaticity histogram distance, 0-1; 1 keeps every window, as the "
        "thesis does). Until session 17: 0.6; session 18: 0.3 with the symmetric "
        "distance.")] = 0.2,
    cascade_colour_share: Annotated[float, typer.Option(
        help="--cascade: compare a window's colours with its object's one way, as if the "
        "object filled only this share of the window (0-1; 0: the symmetric distance, "
        "which counts the window's background against the object).")] = 0.7,
    cascade_stages: Annotated[int, typer.Option(
        help="--cascade: run each cascade cut to its first this many stages (the memory "
        "keeps them all; 0: every stage trained, as the thesis). Fewer stages find more "
        "of the object and more clutter, which the colour filter then drops. Until "
        "session 17: 0.")] = 12,
    cascade_link: Annotated[bool, typer.Option(
        help="--cascade: one cascade for each set of linked groups (their keypoint "
        "detectors find each other's fragments, colours close), learned from all their "
        "fragments and kept under the set's largest group: one object's views often "
        "fall into several groups. Off: one cascade per group, from its own.")] = True,
    cascade_size_range: Annotated[str, typer.Option(
        help="--cascade: search each cascade's windows only between LOW and HIGH times "
        "the sizes of the fragments it learned from, as LOW,HIGH (HIGH may be inf); 0: "
        "every size, as the thesis and this loop until session 19 (5x slower per "
        "frame).")] = "0.5,2",
    cascade_object_box: Annotated[bool, typer.Option(
        help="--cascade: compare a window's colours over the box its object fills there "
        "(the shape of the fragments its cascade learned from), not the whole "
        "window.")] = True,
    cascade_frames: Annotated[int, typer.Option(
        help="--cascade: the recent frames held in RAM for the cascades' negatives (at "
        "least 60; 300 hold 70 MB of 320x240 frames, 280 MB of 640x480 ones).")] = 300,
    cascade_workers: Annotated[int, typer.Option(
        help="--cascade: train the cascades off the loop, on this many worker processes "
        "(a local dask cluster), while the frames go on; a finished cascade runs from "
        "the next frame, and those still training at the end are waited for. 0: train "
        "each inside the frame that made it due (the frame waits).")] = 1,
    cascade_scheduler: Annotated[str | None, typer.Option(
        help="--cascade: train the cascades on this dask scheduler "
        "(tcp://host:8786) instead of a local cluster.")] = None,
    perception_side: Annotated[int, typer.Option(
        help="Extract and group on the frame shrunk to this long side (the thesis's "
        "320x240); the detectors learn from and search the full frame. 0: everything at "
        "the frame's own size.")] = 320,
    sim_frame: Annotated[str, typer.Option(
        help="--sim: the simulated camera's frame, WxH (4:3, at least 320x240).")
    ] = "320x240",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Learn objects on-line from images, a video, a camera or the simulator (thesis
    Fig. 9).

    Per frame: detect the objects already learned (anywhere, salient or not), extract the
    salient objects, group them (Algorithm 1), and train a keypoint detector for every
    group that reached --min-members fragments. Everything goes to the --memory file, one
    transaction per frame; rerunning on the same input continues where it stopped
    (frames already in the memory are skipped). Writes an HTML gallery of the groups.
    """
    from ..errors import ParameterError
    from ..memory import Memory

    chosen = [x is not None for x in (images, video, camera, sim)]
    if sum(chosen) != 1:
        raise ParameterError("give exactly one of --images DIR, --video FILE, --camera N, "
                             "--sim N")
    if sim is not None and sim < 1:
        raise ParameterError(f"--sim must be >= 1 object, got {sim}")
    if every < 1:
        raise ParameterError(f"--every must be >= 1, got {every}")
    if cascade_neighbours < 0:
        raise ParameterError(f"--cascade-neighbours must be >= 0, got {cascade_neighbours}")
    if perception_side != 0 and perception_side < 16:
        raise ParameterError(f"--perception-side must be 0 or >= 16, got {perception_side}")
    from ..robot.sim import check_frame

    frame = check_frame(sim_frame)
    if not 0.0 < cascade_max_colour <= 1.0:
        raise ParameterError(
            f"--cascade-max-colour must be in (0, 1], got {cascade_max_colour}")
    if cascade_stages < 0:
        raise ParameterError(f"--cascade-stages must be >= 0, got {cascade_stages}")
    if not 0.0 <= cascade_colour_share <= 1.0:
        raise ParameterError(
            f"--cascade-colour-share must be in [0, 1], got {cascade_colour_share}")
    size_range = _size_range(cascade_size_range)
    from ..learning import CASCADE_OTHER_FRAMES

    if cascade_workers < 0:
        raise ParameterError(f"--cascade-workers must be >= 0, got {cascade_workers}")
    if cascade_frames < CASCADE_OTHER_FRAMES:
        raise ParameterError(
            f"--cascade-frames must be >= {CASCADE_OTHER_FRAMES}, got {cascade_frames}")
    if config is None:
        config = "tabletop" if sim is not None else "robot-mbd"
    from ..grouping import grouper_for

    asked = t_chroma is not None or t_area is not None
    # first: a foreign or damaged file is refused before any work; an existing memory
    # continues with the thresholds it was made with, unless --t-chroma or --t-area
    # asks otherwise (then they must be its own)
    mem = Memory(memory, grouper=grouper_for(config, t_chroma, t_area) if asked else None,
                 new_grouper=grouper_for(config))
    try:
        _learn(mem, memory, images, video, camera, out, min_members, method, p, config,
               every, max_frames, budget_ms, quiet, cascade, (sim, sim_photos, seed, frame),
               cascade_neighbours=cascade_neighbours, cascade_max_colour=cascade_max_colour,
               cascade_stages=cascade_stages or None, perception_side=perception_side or None,
               cascade_link=cascade_link, cascade_colour_share=cascade_colour_share or None,
               cascade_size_range=size_range, cascade_object_box=cascade_object_box,
               cascade_frames=cascade_frames, cascade_workers=cascade_workers,
               cascade_scheduler=cascade_scheduler)
    finally:
        mem.close()


def _size_range(text: str) -> tuple[float, float] | None:
    """``--cascade-size-range``: "LOW,HIGH" as a pair (checked by
    :func:`curiosa.learning.check_size_range`), "0" as None."""
    from ..errors import ParameterError
    from ..learning import check_size_range

    if text.strip() == "0":
        return None
    try:
        return check_size_range(text.split(","), "--cascade-size-range")
    except ParameterError:  # reworded for the command line
        raise ParameterError("--cascade-size-range must be LOW,HIGH with 0 < LOW <= 1 <= "
                             f"HIGH (e.g. 0.5,2), or 0 for every size; got {text!r}") from None


def _frames_from_sim(n: int, photos: Path, seed: int, every: int,
                     frame: tuple[int, int] = (320, 240)
                     ) -> Iterator[tuple[str, str, np.ndarray]]:
    """The simulated robot's view while a tutor shows it ``n`` objects (three more stand
    beside them); the room is papered with the photographs left after wrapping them."""
    from ..errors import DatasetError
    from ..io import list_images
    from ..robot import Context, SimulatedWorld, object_catalogue, tutor_show

    if not photos.is_dir():
        raise DatasetError(f"{photos}: no such folder of photographs (--sim-photos)")
    files = [str(f) for f in list_images([photos])]
    specs = object_catalogue(n + 3, files, seed=seed)
    used = {s.texture for s in specs}
    walls = tuple(f for f in files if f not in used)[:10] or tuple(files[:1])
    with SimulatedWorld(width=frame[0], height=frame[1], seed=seed) as world:
        world.set_context(Context(walls=walls))
        for k, (spec, obs) in enumerate(tutor_show(world, specs[:n], specs[n:], seed=seed)):
            if k % every == 0:
                yield f"sim{seed}#{k:06d}", f"sim:{spec.name}", obs.image


def _learn(mem, memory, images, video, camera, out, min_members, method, p, config, every,
           max_frames, budget_ms, quiet, cascade, sim, *, cascade_neighbours: int,
           cascade_max_colour: float, cascade_stages: int | None,
           perception_side: int | None, cascade_link: bool,
           cascade_colour_share: float | None,
           cascade_size_range: tuple[float, float] | None,
           cascade_object_box: bool, cascade_frames: int, cascade_workers: int,
           cascade_scheduler: str | None) -> None:
    # no defaults here: the command's options are the one place that sets them
    import cv2
    from tqdm import tqdm

    from ..errors import ParameterError
    from ..learning import ObjectLearner, write_gallery

    if images is not None:
        frames = _frames_from_images(images)
        total = None
        from ..io import list_images

        total = len(list_images([images]))
    elif video is not None:
        if not video.exists():
            raise ParameterError(f"{video}: no such video file")
        cap = cv2.VideoCapture(str(video))
        if not cap.isOpened():
            raise ParameterError(f"{video}: cannot open as a video")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        total = (n + every - 1) // every if n > 0 else None
        frames = _frames_from_capture(cap, video.name, every, live=False)
    elif sim[0] is not None:
        frames = _frames_from_sim(sim[0], sim[1], sim[2], every, sim[3])
        total = (18 * sim[0] + every - 1) // every
    else:
        cap = cv2.VideoCapture(int(camera))
        if not cap.isOpened():
            raise ParameterError(f"camera {camera}: cannot open")
        total = None
        frames = _frames_from_capture(cap, f"camera{camera}", every, live=True)

    out_dir = out if out is not None else memory.with_name(memory.name + ".gallery")
    learner = ObjectLearner(mem, min_members=min_members, method=method, p=p,
                            config=config, budget_ms=budget_ms, cascade=cascade,
                            cascade_neighbours=cascade_neighbours,
                            cascade_max_colour=cascade_max_colour,
                            cascade_stages=cascade_stages, cascade_link=cascade_link,
                            cascade_colour_share=cascade_colour_share,
                            cascade_size_range=cascade_size_range,
                            cascade_object_box=cascade_object_box,
                            cascade_frames=cascade_frames, perception_side=perception_side,
                            cascade_workers=cascade_workers,
                            cascade_scheduler=cascade_scheduler)
    done = skipped = n_det = 0
    interrupted = False
    bar = tqdm(total=total, desc="learning", unit="frame", disable=quiet)
    try:
        for fid, source, img in frames:
            bar.update(1)
            if mem.has_image(fid):
                skipped += 1
                continue
            res = learner.step(img, fid, source)
            done += 1
            n_det += len(res.detections) + len(res.cascade_detections)
            shown = {"groups": len(mem.grouper), "detectors": len(learner.detector)}
            if cascade:
                shown["cascades"] = len(learner.cascades)
                if cascade_workers or cascade_scheduler:
                    shown["training"] = len(learner.cascades_training_)
                    shown["queued"] = len(learner.cascades_waiting_)
            bar.set_postfix(**shown, seen=n_det)
            if max_frames is not None and done >= max_frames:
                break
    except KeyboardInterrupt:
        interrupted = True
        typer.echo("interrupted: the frames learned so far are kept")
    except BaseException:  # a bad frame: what trained is kept, the workers stopped
        learner.finish(wait=False)
        raise
    finally:
        bar.close()
    pending = len(learner.cascades_training_) + len(learner.cascades_waiting_)
    if pending and not interrupted:
        typer.echo(f"waiting for {pending} cascade(s) to train (Ctrl-C stops waiting; "
                   "they are queued again at the next run)")
    try:  # the cascades still training (nothing without --cascade-workers)
        stored = learner.finish(wait=not interrupted, progress=not quiet)
    except KeyboardInterrupt:
        stored = learner.finish(wait=False)
        typer.echo("interrupted: the cascades not yet trained are queued again at the "
                   "next run")
    if stored:
        typer.echo(f"{stored} cascade(s) trained off the loop stored at the end")
    page = write_gallery(mem, out_dir, min_members=min(2, min_members))
    typer.echo(
        f"{done} new frame(s) ({skipped} already in memory), {len(mem.grouper)} group(s), "
        f"{len(learner.detector)} object detector(s)"
        + (f", {len(learner.cascades)} cascade(s)" if cascade else "")
        + f", {n_det} detection(s); "
        f"memory {memory}; gallery {page}"
    )


#: The composites' data, as ``bench objects`` and ``bench loop`` take it.
CoilOption = Annotated[Path, typer.Option(help="COIL-100 folder.")]
COIL = Path("../shared/data/coil100")
BackgroundsOption = Annotated[list[Path], typer.Option(
    "--backgrounds", help="Saliency dataset folders (images/ + masks/) for backgrounds.")]
BACKGROUNDS = [Path("../shared/data/saliency/SOD"), Path("../shared/data/saliency/ECSSD")]


def bench_objects_command(
    coil: CoilOption = COIL,
    backgrounds: BackgroundsOption = BACKGROUNDS,
    objects: Annotated[int, typer.Option(help="Objects learned.")] = 20,
    scale_objects: Annotated[int, typer.Option(help="Objects learned for the 33 ms "
                                               "frame-budget test.")] = 50,
    seed: Annotated[int, typer.Option(help="Random seed (scenes, objects, backgrounds).")] = 0,
    config: Annotated[str | None, typer.Option(
        help="Perception parameters (robot-mbd, robot, tabletop, default, thesis). "
        "Default: robot-mbd for the composites, tabletop for --world sim.",
        show_default=False)] = None,
    p: Annotated[float, typer.Option("--p", help="Visual attention scale.")] = 0.4,
    t_chroma: Annotated[float | None, typer.Option(
        help="Grouping's chromaticity threshold (0-1]. Default: 0.25 with robot-mbd, the "
        "thesis's 0.35 otherwise.", show_default=False)] = None,
    t_area: Annotated[float | None, typer.Option(
        help="Grouping's area threshold (> 1: a fragment joins a group when its area is "
        "within this factor of the group's median). Default: 2 with robot-mbd, the "
        "thesis's 10 otherwise.", show_default=False)] = None,
    out: Annotated[Path, typer.Option(help="Results folder.")] = Path("bench/results"),
    quick: Annotated[bool, typer.Option(help="Small run (5 objects) to check the "
                                        "pipeline; writes to OUT/objects-quick.")] = False,
    world: Annotated[str, typer.Option(
        help="'coil': COIL-100 views composited onto the --backgrounds photographs; 'sim': "
        "frames rendered by the simulator (pybullet), objects on a table in rooms papered "
        "with the --backgrounds photographs; writes objects-sim.*.")] = "coil",
    cascade: Annotated[
        str,
        typer.Option(help="Also train and measure the Viola-Jones cascade on these COIL "
                     "objects (comma-separated ids, e.g. 26,45,6,48; several minutes each); "
                     "writes cascade.md."),
    ] = "",
    group_cascades: Annotated[
        bool,
        typer.Option(help="Also train a Viola-Jones cascade for the full pipeline's "
                     "detector groups (about 1.5 minutes each on one core) and measure "
                     "them on the same test frames, alone and together with SIFT."),
    ] = False,
    learn_views: Annotated[int, typer.Option(
        help="Learning frames per object (the thesis used 100-600; 18 by default until "
        "session 22). With --world sim: evenly over the turn, in three tutor sessions (a "
        "multiple of 3). COIL: 18 (0, 20, ..., 340 degrees) or a multiple of 27 (the "
        "views that are not test views, turn after turn, each frame a new scene).")] = 108,
    frame: Annotated[str, typer.Option(
        help="With --world sim: the camera's frame, WxH (4:3). Above 320x240 the "
        "perception runs on the frame shrunk to 320x240 and the detectors on the full "
        "frame.")] = "320x240",
    cascade_groups: Annotated[
        str,
        typer.Option(help="With --group-cascades: 'all' detector groups, each learned "
                     "object's 'largest' group, each learned object's largest set of "
                     "'linked' groups (groups whose SIFT detectors fire on each other's "
                     "fragments, colours close), merged, or every such set ('sets', as "
                     "the learning loop trains them)."),
    ] = "all",
    workers: Annotated[int | None, typer.Option(
        help="Local dask worker processes that train the cascades (default: one per "
        "core; 0: in this process).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="Address of a dask scheduler to train the cascades on instead.")] = None,
) -> None:
    """Object learning on COIL-100 views composited onto cluttered photographs, or
    (--world sim) on the simulator's table scenes.

    Measures: correct extraction of the presented object (thesis 82 %), fragments in the
    right group (thesis 96 %), keypoint detection and false-positive rates on held-out
    views and backgrounds (thesis 90.3 % / 0.5 %), ms per frame, and detection of 50
    learned objects within a 33 ms frame on one core. Writes objects.md, objects.json and
    objects_gallery.png to --out.
    """
    from ..errors import ParameterError
    from ..objects_bench import run_objects_bench

    try:
        cascade_ids = tuple(int(v) for v in cascade.split(",") if v.strip())
    except ValueError:
        raise ParameterError(
            f"--cascade takes COIL object ids like 26,45, got {cascade!r}"
        ) from None
    if workers is not None and scheduler:
        raise ParameterError("give either --workers or --scheduler, not both")
    if quick:  # a check run must not overwrite the real figures
        out = out / "objects-quick"
    res = run_objects_bench(coil=coil, backgrounds=backgrounds, n_objects=5 if quick else
                            objects, n_scale=10 if quick else scale_objects, seed=seed,
                            config=config, p=p, out=out, progress=True, world=world,
                            cascades=group_cascades, cascade_groups=cascade_groups,
                            workers=workers, scheduler=scheduler, learn_views=learn_views,
                            frame=frame, t_chroma=t_chroma, t_area=t_area)
    typer.echo(res["summary"])
    if cascade_ids:
        from ..detectors.cascade import run_cascade_benchmark

        run_cascade_benchmark(out, objects=cascade_ids, progress=True)
        typer.echo(f"cascade detector on objects {cascade_ids}: see {out / 'cascade.md'}")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("learn-objects")(learn_objects_command)
    bench_app.command("objects")(bench_objects_command)
