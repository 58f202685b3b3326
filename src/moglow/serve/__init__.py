"""moglow serve: live gestures over a WebSocket (docs/serve.md).

`moglow.serve.server.create_app(LiveModels([...]))` is the Starlette app; `run_serve` is `moglow
serve`; `moglow.serve.client` is a Python client. Nothing here is imported until used, so that
the client needs numpy and websockets only."""
