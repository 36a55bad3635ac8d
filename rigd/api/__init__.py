"""Live operation: the control endpoint of a running daemon (docs/operation.md).

- methods.py: each request's params model and what it does, by name (the registry);
  refused.py: params validated by a model, a refusal (Invalid) naming the field, and hello's
  model: all the API gateway process imports of them;
- commands.py: the command path: a request validated on any thread, queued, and applied by the
  loop in the update phase of its next tick (Controls); the [[commands]] schedule rides it too;
- transfer.py: the bumpless parts: the blended switch of law, rate-limited references;
- protocol.py: JSON-RPC 2.0, one request per line; server.py: the endpoint's thread (a Unix
  socket, optionally loopback TCP with a token); paths.py: where the socket lives;
- client.py: the synchronous client `rigd ctl` uses; web/: the operator page (aiohttp).
"""
