"""The template designer's clash term (mjx_graspadmm.assets.template_design.Designer)."""

from __future__ import annotations

from mjx_graspadmm.assets import fingertip_design as fd
from mjx_graspadmm.assets.template_design import Designer


def test_keep_apart_as_at_spares_the_rest_pose_near_contacts_only():
    """On the built-in Shadow hand (knuckles side by side, under 4 mm apart) the one-sided
    4 mm clash term reads 3.5 mm at the fingertip designer's rest pose; after
    ``keep_apart_as_at`` that pose reads 0 (4 knuckle pairs spared), while the index finger
    spread 0.1 rad into the middle finger still clashes (11 mm measured; >= 5 mm asserted)."""
    d = Designer("shadow_right", margin=0.004, one_sided=True)
    joints_of = fd.finger_joints(d.hand, d.hand.model())
    q = fd.rest_pose(d.hand, joints_of, "th")
    assert d.self_collision(q) > 0.003
    pairs = d.keep_apart_as_at(q)
    assert len(pairs) == 4 and ("rh_ffknuckle", "rh_mfknuckle") in pairs
    assert d.self_collision(q) == 0.0
    spread = q.copy()
    spread[d.hand.joint_names.index("rh_FFJ4")] = 0.1
    assert d.self_collision(spread) >= 0.005
