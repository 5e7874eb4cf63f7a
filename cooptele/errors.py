"""The errors cooptele raises for bad input: one line per problem, each naming its key."""


class ConfigError(ValueError):
    """A scenario, sweep or command line that cannot be run; ``str()`` is one line per
    problem, each naming the key (or file, or argument) and the rule."""
