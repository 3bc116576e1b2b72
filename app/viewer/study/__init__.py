"""The Study view (`antleg study show RESULTS`): a results folder's scatter, front and points' legs."""

from app.viewer.study.app import StudyView
from app.viewer.study.data import StudyData, StudyViewError
from app.viewer.study.serve import start

__all__ = ["StudyData", "StudyView", "StudyViewError", "start"]
