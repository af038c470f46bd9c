"""A dive as users hand it over: a dive folder (log, objects.yaml, optional truth/ and auvpost.yaml) or a bare log."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from auvpost.io.bag import DiveLog, ReadOptions, find_log
from auvpost.io.hydro.survey import SurveyLog, survey_files
from auvpost.io.truth import check_truth_folder


def open_log(path: Path, options: ReadOptions) -> DiveLog | SurveyLog:
    """The reader of a dive's log: a ROS log, or an echosounder's own files (one, or a folder of lines)."""
    return SurveyLog(path, options=options) if survey_files(path) is not None else DiveLog(path, options=options)


@dataclass(frozen=True)
class DiveInput:
    log: Path
    folder: Path | None  # the dive folder, None for a bare log
    objects: Path | None
    truth: Path | None

    @classmethod
    def resolve(cls, path: Path, *, objects: Path | None = None, truth: Path | None = None) -> DiveInput:
        """Find the log and the files that travel with it; explicit paths win over the folder's own."""
        path = Path(path)
        if survey_files(path) is not None:
            log = path
            folder = path if path.is_dir() else (path.parent if (path.parent / "objects.yaml").exists() else None)
        else:
            log = find_log(path)
            folder = path if path.is_dir() and log != path else (log.parent if (log.parent / "objects.yaml").exists() else None)
        if folder is not None:
            if objects is None and (folder / "objects.yaml").exists():
                objects = folder / "objects.yaml"
            if truth is None and (folder / "truth").is_dir():
                truth = folder / "truth"
        return cls(log=log, folder=folder, objects=objects, truth=None if truth is None else check_truth_folder(truth))
