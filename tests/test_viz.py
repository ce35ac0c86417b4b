import numpy as np

from rapm_pin import viz


def test_meshcat_poses_and_static_html(mech, traj):
    viewer = viz.show(mech, traj.q[0])
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        proc = viewer.viz.viewer.window.server_proc
        assert proc.poll() is None
        for q in traj.q[::250]:
            viewer.show(q)
        # the displayed tree closes every loop: coupler tips on the mandible's M_i
        data = viewer.viz.data
        model = viewer.model
        import pinocchio as pin

        pin.framesForwardKinematics(model, data, viewer.configurations(traj.q[-1])[0])
        for c in mech.chains:
            a = data.oMf[model.getFrameId(f"{c.name}_M_coupler", pin.BODY)].translation
            b = data.oMf[model.getFrameId(f"{c.name}_M_ee", pin.BODY)].translation
            assert np.max(np.abs(a - b)) < 1e-12
        html = viewer.static_html()
        assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:200].lower()
        commands = viz.scene_commands(html)
        paths = {c.get("path", "") for c in commands}
        assert any(p.startswith("/meshcat/rapm/visuals/mandible") for p in paths)
        for c in mech.chains:
            assert any(p.startswith(f"/meshcat/rapm/visuals/{c.name}_coupler") for p in paths)
        assert sum(c["type"] == "set_object" for c in commands) >= 40
    finally:
        viewer.close()
    assert proc.poll() is not None
