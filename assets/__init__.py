"""MJCF model, scene and scenario files of space-capture (package data)."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
MODEL_XML = ASSETS_DIR / "space_capture.xml"
SCENE_XML = ASSETS_DIR / "scene.xml"
SCENARIO_DIR = ASSETS_DIR / "scenarios"
LAMBDA_DIR = ASSETS_DIR / "lambdas"
