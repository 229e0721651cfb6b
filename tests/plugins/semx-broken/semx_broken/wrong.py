"""A plugin that imports fine but does not honour the detector protocol."""

from pydantic import BaseModel


class NotADetector:
    Params = BaseModel

    def __init__(self, params, ctx):
        pass

    def detect(self, frame):
        return []
