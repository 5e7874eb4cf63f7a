"""cooptele: differentiable batch simulator of cooperative aerial tele-manipulation.

Implements Mohammadi, Franchi, Barcelli, Prattichizzo, "Cooperative Aerial
Tele-Manipulation with Haptic Feedback", IROS 2016. Equation numbers in
docstrings are the paper's.
"""

__version__ = "0.1.0"

from cooptele import _engine  # noqa: E402,F401  (imports MJX quietly before any module does)
