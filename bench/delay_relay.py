"""A TCP delay line for bench/netns_drill.py (the kernel here has no ``sch_netem``), standard library only.

    python -m bench.delay_relay PORT HOST TARGET_PORT DELAY_S JITTER_S

Listens on 127.0.0.1:PORT and relays every connection to HOST:TARGET_PORT, each chunk delivered DELAY_S ± JITTER_S
after it arrived, in order, in both directions: what a path with that one-way latency does to a TCP stream.
"""

from __future__ import annotations

import asyncio
import random
import sys
import time


def relay_main(port: int, host: str, target_port: int, delay_s: float, jitter_s: float) -> None:
    async def pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        queue: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()

        async def deliver() -> None:
            last = 0.0
            while True:
                due, data = await queue.get()
                if not data:
                    break
                last = max(last, due)  # in order: never before the chunk ahead of it
                await asyncio.sleep(max(0.0, last - time.monotonic()))
                writer.write(data)
                await writer.drain()
            writer.close()

        task = asyncio.create_task(deliver())
        while True:
            data = await reader.read(65536)
            d = max(0.0, random.gauss(delay_s, jitter_s / 2)) if jitter_s else delay_s
            await queue.put((time.monotonic() + d, data))
            if not data:
                break
        await task

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_r, up_w = await asyncio.open_connection(host, target_port)
        except OSError:
            writer.close()
            return
        await asyncio.gather(pipe(reader, up_w), pipe(up_r, writer), return_exceptions=True)

    async def serve() -> None:
        server = await asyncio.start_server(handle, "127.0.0.1", port)
        async with server:
            await server.serve_forever()

    asyncio.run(serve())


if __name__ == "__main__":
    port, host, target, delay, jitter = sys.argv[1:6]
    relay_main(int(port), host, int(target), float(delay), float(jitter))
