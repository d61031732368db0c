"""Drives the add-on in a real Blender window (run under Xvfb by test_ui.py): the modal run, the redo of the last
run with a changed property (what the Adjust Last Operation panel does), cancelling with Esc, and the sidebar panel
with its statistics. Steps run from bpy.app.timers; the outcome goes to the JSON file named after "--"."""

import json
import os
import sys
import threading
import traceback

import bpy

OUT = sys.argv[sys.argv.index("--") + 1]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                                "addon"))
import tmesh_layout  # noqa: E402

tmesh_layout.register()
outcome = {"steps": [], "errors": []}


def view3d():
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    return win, area, next(r for r in area.regions if r.type == "WINDOW")


def override():
    win, area, region = view3d()
    return bpy.context.temp_override(window=win, area=area, region=region)


def results(name):
    return sorted(o.name for o in bpy.data.objects if o.get("tmesh_source") == name)


def finish():
    with open(OUT, "w") as f:
        json.dump(outcome, f)
    bpy.ops.wm.quit_blender()


def run_steps():
    """A generator of steps; each yield waits that many seconds (or until a condition, polled every 0.1 s)."""
    win, area, _ = view3d()
    win.event_simulate(type="ESC", value="PRESS")  # closes the splash screen
    win.event_simulate(type="ESC", value="RELEASE")
    yield 0.3
    bpy.ops.mesh.primitive_torus_add()
    torus = bpy.context.active_object
    bpy.ops.ed.undo_push(message="torus")
    with override():
        outcome["invoke"] = list(bpy.ops.object.tmesh_layout("INVOKE_DEFAULT"))
    for _ in range(600):
        if results(torus.name):
            break
        yield 0.1
    outcome["modal_results"] = results(torus.name)
    outcome["modal_stats"] = json.loads(bpy.data.objects[torus.name + "_tmesh"]["tmesh_stats"])
    last = bpy.context.window_manager.operators[-1]
    outcome["last_operator"] = last.bl_idname
    outcome["last_max_aspect"] = last.properties.max_aspect
    outcome["scene_max_aspect"] = bpy.context.scene.tmesh_layout.max_aspect
    yield 0.5
    with override():
        bpy.ops.screen.screenshot(filepath=os.path.join(os.path.dirname(OUT), "after_run.png"))

    # Redo with another value, as the redo panel does: the last operator's property, then undo and repeat.
    name = torus.name  # the undo replaces the objects: keep names, not references
    last.properties.until = "optimize"
    last.properties.target_patches = 16
    with override():
        outcome["redo"] = list(bpy.ops.ed.undo_redo())
    yield 0.5
    redone = bpy.data.objects.get(name + "_tmesh")
    outcome["redo_results"] = results(name)
    outcome["redo_stages"] = redone["tmesh_stages"] if redone else None
    outcome["redo_stats"] = json.loads(redone["tmesh_stats"]) if redone else None
    outcome["redo_last_target"] = bpy.context.window_manager.operators[-1].properties.target_patches
    # The sidebar panel with the statistics of the result, drawn in the window (as a popup: the sidebar's tab
    # cannot be chosen from Python in 3.4); a draw error would print a traceback.
    win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=640, y=400)
    with override():
        outcome["call_panel"] = list(bpy.ops.wm.call_panel(name="VIEW3D_PT_tmesh_layout", keep_open=True))
    yield 0.5
    with override():
        bpy.ops.screen.screenshot(filepath=os.path.join(os.path.dirname(OUT), "after_redo.png"))
    win.event_simulate(type="MOUSEMOVE", value="NOTHING", x=10, y=790)  # away: the popup closes
    yield 0.3

    # Cancel: a slower run, Esc pressed while it runs: nothing created, the scene as before.
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=6, location=(4, 0, 0))
    sphere = bpy.context.active_object.name
    before = sorted(o.name for o in bpy.data.objects)
    with override():
        outcome["invoke_cancel"] = list(bpy.ops.object.tmesh_layout("INVOKE_DEFAULT"))
    yield 0.5
    outcome["worker_running_before_esc"] = _worker_running()
    win.event_simulate(type="ESC", value="PRESS")
    win.event_simulate(type="ESC", value="RELEASE")
    for _ in range(600):
        yield 0.1
        if not _worker_running():
            break
    yield 0.5  # the modal's next timer event ends it
    outcome["worker_running_after_esc"] = _worker_running()
    outcome["cancel_objects_same"] = sorted(o.name for o in bpy.data.objects) == before
    outcome["cancel_results"] = results(sphere)


def _worker_running():
    """Whether the add-on's worker thread (job.Job.run_in_thread) is alive."""
    return any(t.name == "tmesh_layout" and t.is_alive() for t in threading.enumerate())


steps = run_steps()


def tick():
    try:
        wait = next(steps)
        return max(wait, 0.05)
    except StopIteration:
        finish()
    except Exception:  # noqa: BLE001 (reported to the test)
        outcome["errors"].append(traceback.format_exc())
        finish()
    return None


bpy.app.timers.register(tick, first_interval=1.0)
