"""The paper's five sliding-mode laws, selectable by name."""

from .ablsmc import ABLSMC, DYDU_CHOICES
from .asmc import ASMC
from .base import Controller
from .dobsmc import DOBSMC35, DOBSMC36, NDOSMC

KINDS = ("ablsmc", "asmc", "dobsmc35", "dobsmc36", "ndosmc")

__all__ = ["ABLSMC", "ASMC", "DOBSMC35", "DOBSMC36", "NDOSMC", "Controller", "DYDU_CHOICES", "KINDS"]
