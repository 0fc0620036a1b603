"""Why an offline run ended without its result (:func:`controller.simulate.run_offline`); a
module of its own, so that a command's parser can name them without the numerical libraries."""


class RunFailure(Exception):
    """An offline run that ended without its result."""


class LoopFailure(RunFailure, ArithmeticError):
    """The loop released the bench because its command came out non-finite."""


class BenchTrip(RunFailure, RuntimeError):
    """The bench's command gate tripped (its reason): the saturation guard, in an offline run."""
