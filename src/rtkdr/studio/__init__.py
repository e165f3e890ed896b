"""``rtkdr studio``: the paper's simulation tool as a local web application (docs/studio.md).

Layout: :mod:`~rtkdr.studio.recording` (a run with what the debugger needs),
:mod:`~rtkdr.studio.epochs` (3.3's interval-DR validation replayed per epoch),
:mod:`~rtkdr.studio.params_api` (the parameters panel), :mod:`~rtkdr.studio.figures`
(the viewer's figures, metrics tables), :mod:`~rtkdr.studio.video`,
:mod:`~rtkdr.studio.jobs` (the background worker), :mod:`~rtkdr.studio.state`
(drives, run histories, baselines), :mod:`~rtkdr.studio.compare` (two runs compared: the difference plot),
:mod:`~rtkdr.studio.app` (HTTP API), :mod:`~rtkdr.studio.guard` (Host/Origin, the start's token, the body limit),
:mod:`~rtkdr.studio.server` (loopback bind, uvicorn). starlette/uvicorn are imported only by app/server (guard is plain ASGI).
"""
