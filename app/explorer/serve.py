"""The explorer as a Panel script: ``panel serve app/explorer/serve.py`` (with pairflow installed).

Everything lives in importable modules: Panel clears a served script's globals when a session
ends, and a worker still running code defined here would crash.
"""
from pairflow.app.explorer.page import create_app

create_app().servable(title="pairflow explorer")
