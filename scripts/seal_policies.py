"""Re-record the SHA-256 of every file of the shipped policies in their manifests.

Run after changing a file under policies/ on purpose (re-training, a rewritten anchor): loading refuses a
shipped policy whose files do not match their manifest (tests/test_safe_load.py checks them all).
    python scripts/seal_policies.py
"""
from __future__ import annotations

from narrow_road.files import SHIPPED_POLICIES
from narrow_road.policy_folders import seal_folder

if __name__ == "__main__":
    for folder in sorted(SHIPPED_POLICIES.iterdir()):
        if (folder / "manifest.json").is_file():
            man = seal_folder(folder)
            print(folder.name, ", ".join(f"{k} {v[:12]}" for k, v in man["sha256"].items()))
