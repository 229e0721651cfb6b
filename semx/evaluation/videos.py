"""Which episodes of an evaluation are filmed, where their videos go, and the index of them.

``semx eval --video N`` films the first ``N`` episodes of each policy, in the protocol's order
(scene by scene, each scene's episodes in turn): the same (scene, start pose) for every row, so
their videos can be watched side by side. Each goes to ``<out>/videos/<policy>-<scene>-ep<k>``
(``.webm``, or ``.gif`` where no WebM encoder opens, :mod:`semx.video.encode`), and
``videos.json`` lists them. Filming reads what the episode shows and changes none of its
records (``benchmarks/video.py``, ``tests/video/test_eval_video.py``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

#: the videos' folder under the evaluation's output folder
VIDEO_DIR = "videos"
INDEX = "videos.json"


@dataclass(frozen=True)
class VideoRequest:
    """Film the first ``episodes`` episodes of each policy into ``folder`` at ``fps``."""

    folder: str
    episodes: int
    fps: float = 5.0


def slug(text: str) -> str:
    """``text`` as a file-name part: lower case, runs of other characters as one ``-``."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "policy"


def stem_for(request: VideoRequest | None, label: str, scene_index: int, scene_id: str, episode: int,
             episodes_per_scene: int) -> str | None:
    """The video stem of this episode, or None when it is not among the first ``N`` of its policy."""
    if request is None or scene_index * episodes_per_scene + episode >= request.episodes:
        return None
    return str(Path(request.folder) / f"{slug(label)}-{slug(scene_id)}-ep{episode + 1}")


def written(request: VideoRequest, jobs: Sequence[tuple[str, str, int]]) -> list[dict[str, Any]]:
    """The videos of ``jobs`` (label, scene, episode) found on disk, for the index and the report."""
    out = []
    for label, scene_id, episode in jobs:
        stem = Path(request.folder) / f"{slug(label)}-{slug(scene_id)}-ep{episode + 1}"
        for suffix, mime in ((".webm", "video/webm"), (".gif", "image/gif")):
            if stem.with_suffix(suffix).is_file():
                out.append({"policy": label, "scene_id": scene_id, "episode": episode,
                            "file": f"{VIDEO_DIR}/{stem.name}{suffix}", "mime": mime})
                break
    return out


def write_index(out: Path, entries: list[dict[str, Any]]) -> Path:
    path = Path(out) / VIDEO_DIR / INDEX
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(entries, indent=1) + "\n", encoding="utf-8")
    return path


def read_index(out: Path) -> list[dict[str, Any]]:
    path = Path(out) / VIDEO_DIR / INDEX
    if not path.is_file():
        return []
    data = json.loads(path.read_text(encoding="utf-8"))
    return data if isinstance(data, list) else []
