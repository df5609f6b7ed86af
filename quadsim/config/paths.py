"""Where the repository keeps the scenarios and the vehicle's model."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = ROOT / "configs"
MODEL_PATH = ROOT / "models" / "planar_quadrotor.xml"
