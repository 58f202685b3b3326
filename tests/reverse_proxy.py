"""A small reverse proxy for the tests, as nginx's `location /study/ { proxy_pass ...; }`:
requests under `prefix` go to `upstream` (the prefix stripped, as `proxy_pass
http://127.0.0.1:8000/;` does, or passed on), with X-Forwarded-For / -Proto / -Host and the
upstream's own Host (nginx's default); the bare prefix is redirected to prefix + "/" when
stripping (as nginx does). Responses, Range requests included, are streamed back."""

from __future__ import annotations

import httpx

HOP = {b"connection", b"keep-alive", b"transfer-encoding", b"upgrade"}


class ReverseProxy:
    def __init__(self, upstream: str, prefix: str, strip: bool, forwarded_for: str = "203.0.113.7"):
        self.upstream, self.prefix, self.strip, self.forwarded_for = upstream.rstrip("/"), prefix, strip, forwarded_for

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return
        path = scope["path"]
        if self.strip and path == self.prefix:
            await self._answer(send, 301, [(b"location", (self.prefix + "/").encode())])
            return
        if not (path == self.prefix or path.startswith(self.prefix + "/")):
            await self._answer(send, 404, [])
            return
        body = b""
        while True:
            message = await receive()
            body += message.get("body", b"")
            if not message.get("more_body"):
                break
        target = path[len(self.prefix) :] if self.strip else path
        query = scope.get("query_string", b"").decode()
        headers = [(k, v) for k, v in scope["headers"] if k.lower() not in HOP | {b"host", b"content-length"}]
        host = dict(scope["headers"]).get(b"host", b"")
        headers += [
            (b"x-forwarded-for", self.forwarded_for.encode()),
            (b"x-forwarded-proto", b"http"),
            (b"x-forwarded-host", host),
        ]
        async with httpx.AsyncClient() as client:
            request = client.build_request(
                scope["method"], self.upstream + target + ("?" + query if query else ""), headers=headers, content=body
            )
            response = await client.send(request, stream=True)
            await send(
                {
                    "type": "http.response.start",
                    "status": response.status_code,
                    "headers": [(k, v) for k, v in response.headers.raw if k.lower() not in HOP],
                }
            )
            async for chunk in response.aiter_raw():
                await send({"type": "http.response.body", "body": chunk, "more_body": True})
            await send({"type": "http.response.body", "body": b""})
            await response.aclose()

    async def _answer(self, send, status, headers):
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": b""})
