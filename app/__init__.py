"""pairflow explorer: Panel/Bokeh pages showing the solver's flows, and the ``pairflow`` command."""
