"""Named sending policies (``sensors.common_view`` feature options) that tools/bench_vision.py compares.

Each is a set of overrides on the scenario's common-view settings; ``today`` is the uncompressed
policy (every feature, 256-bit descriptors, 1/8 px keypoints, format F2) and ``default`` the
scenario's own settings, whatever the schema's defaults are.
"""

from __future__ import annotations

from uavrel.scenario import CommonViewConfig

TODAY = {"feature_budget": 0, "descriptor_bits": 256, "descriptor_bit_order": "pattern", "keypoint_step_px": 0.125,
         "feature_coder": "f2"}

POLICIES: dict[str, dict] = {
    "today": TODAY,
    "coder zlib": {**TODAY, "feature_coder": "zlib"},
    "coder lzma": {**TODAY, "feature_coder": "lzma"},
    "step 1/4 px": {**TODAY, "feature_coder": "zlib", "keypoint_step_px": 0.25},
    "step 1/2 px": {**TODAY, "feature_coder": "zlib", "keypoint_step_px": 0.5},
    "bits 128": {**TODAY, "feature_coder": "zlib", "descriptor_bits": 128},
    "bits 64": {**TODAY, "feature_coder": "zlib", "descriptor_bits": 64},
    "bits 128 L": {**TODAY, "feature_coder": "zlib", "descriptor_bits": 128, "descriptor_bit_order": "learned"},
    "bits 64 L": {**TODAY, "feature_coder": "zlib", "descriptor_bits": 64, "descriptor_bit_order": "learned"},
    "budget 500": {**TODAY, "feature_budget": 500},
    "budget 300": {**TODAY, "feature_budget": 300},
    "budget 200": {**TODAY, "feature_budget": 200},
    "default": {},
}


def policy_config(base: CommonViewConfig, name: str, extra: dict | None = None) -> CommonViewConfig:
    """``base`` with the overrides of policy ``name`` (validated like a scenario)."""
    return CommonViewConfig.model_validate({**base.model_dump(), **POLICIES[name], **(extra or {})})
