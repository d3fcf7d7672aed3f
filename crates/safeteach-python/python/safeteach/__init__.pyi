from ._safeteach import Controller as Controller
from ._safeteach import Model as Model
from ._safeteach import StepOutput as StepOutput
from ._safeteach import __version__ as __version__
from ._safeteach import simulate as simulate
from ._safeteach import sweep as sweep
