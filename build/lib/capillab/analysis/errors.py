"""The one error the models raise for input outside the physical domain."""


class ModelError(ValueError):
    """A model input lies outside the domain where the model has a solution.

    The message names the input and the reason, in one line.
    """
