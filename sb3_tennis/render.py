"""Drawing a court: RGB frames with Pillow, a matplotlib window for ``render_mode="human"``."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from sb3_tennis import core
from sb3_tennis.core import AGENT_A, AGENT_B, TennisCourts, racket_corners

WIDTH, HEIGHT = 600, 360
SCALE = WIDTH / 25.0  # pixels per world unit: x in [-12.5, 12.5] fills the width
Y_BOTTOM = -4.5  # world y at the bottom edge of the frame
SKY, FLOOR, WALL, NET = (225, 236, 246), (70, 130, 80), (120, 120, 120), (240, 240, 240)
BALL = (230, 200, 20)
RACKET_COLOURS = {AGENT_B: (40, 90, 200), AGENT_A: (200, 60, 50)}


def to_pixels(x: float, y: float) -> tuple[float, float]:
    """World (x, y) to pixel (column, row) of a frame."""
    return (x + 12.5) * SCALE, HEIGHT - (y - Y_BOTTOM) * SCALE


class CourtRenderer:
    """Draws one court of a :class:`TennisCourts` as a ``(360, 600, 3)`` uint8 frame."""

    def __init__(self) -> None:
        self._background = self._draw_background()
        self._figure = None

    @staticmethod
    def _draw_background() -> Image.Image:
        img = Image.new("RGB", (WIDTH, HEIGHT), SKY)
        d = ImageDraw.Draw(img)
        d.rectangle([to_pixels(-12.5, core.FLOOR_Y), (WIDTH, HEIGHT)], fill=FLOOR)
        d.rectangle([(0, 0), to_pixels(-core.WALL_X, Y_BOTTOM)], fill=WALL)
        d.rectangle([to_pixels(core.WALL_X, 20.0), (WIDTH, HEIGHT)], fill=WALL)
        h = float(core.NET_HALF_WIDTH)
        d.rectangle([to_pixels(-h - 0.02, core.NET_TOP), to_pixels(h + 0.02, core.FLOOR_Y)], fill=NET)
        return img

    def draw(self, courts: TennisCourts, court: int = 0) -> np.ndarray:
        img = self._background.copy()
        d = ImageDraw.Draw(img)
        for agent in (AGENT_B, AGENT_A):
            x, y = courts.racket(agent, court)[:2]
            corners = [to_pixels(*p) for p in racket_corners(float(x), float(y), agent)]
            d.polygon(corners, fill=RACKET_COLOURS[agent])
        bx, by = (float(v) for v in courts.ball(court)[:2])
        r = float(core.BALL_RADIUS) * SCALE
        cx, cy = to_pixels(bx, by)
        d.ellipse([cx - r, cy - r, cx + r, cy + r], fill=BALL)
        ret = courts.returns[court]
        d.text((10, 8), f"A (player_1) {ret[AGENT_A]:.2f}", fill=RACKET_COLOURS[AGENT_A])
        d.text((WIDTH - 130, 8), f"B (player_0) {ret[AGENT_B]:.2f}", fill=RACKET_COLOURS[AGENT_B])
        d.text((WIDTH // 2 - 30, 8), f"step {courts.episode_steps(court)}", fill=(60, 60, 60))
        return np.asarray(img)

    def show(self, frame: np.ndarray, fps: int) -> None:
        """Show a frame in a matplotlib window (``render_mode="human"``)."""
        import matplotlib
        import matplotlib.pyplot as plt

        if self._figure is None:
            if matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template"):
                raise RuntimeError(
                    f"render_mode='human' needs a display, but matplotlib's backend is "
                    f"{matplotlib.get_backend()!r}; use render_mode='rgb_array' instead"
                )
            plt.ion()
            self._figure, ax = plt.subplots(figsize=(WIDTH / 100, HEIGHT / 100))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        self._image.set_data(frame)
        plt.pause(1.0 / fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
