"""Top-down pictures of a joint state with PIL only (no window): roads, cars with heading, drones with altitude.

World frames drawn (each player's own coordinates as the games define them):
- intersection: car 1 drives east, car 2 north; d is the front bumper's distance, the crossing at d = R/2;
- narrow road: player 2's global position is (R - px2, py2), heading pi - psi2;
- lane change: both cars in one frame;
- two drones: player 2's global position is (Rx - px2, Ry - py2, pz2); altitude as disc size and label;
- any other game: each player's first two state coordinates as a dot (or its own scene: :func:`register_scene`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np
from PIL import Image, ImageDraw

from .games import Game, Intersection, LaneChange, NarrowRoad, TwoDrones, domain_hull

SIZE = 400
COLOURS = ((40, 110, 220), (230, 140, 20))  # player_0 blue, player_1 orange (labelled in every frame)
ROAD, GRASS, LINE, ALERT = (90, 90, 90), (200, 220, 190), (245, 245, 245), (220, 30, 30)


class Canvas:
    """World rectangle [x0, x1] x [y0, y1] (metres) drawn on a SIZE-wide image, y up."""

    def __init__(self, x0: float, x1: float, y0: float, y1: float, width: int = SIZE) -> None:
        self.x0, self.y1 = x0, y1
        self.scale = width / (x1 - x0)
        self.image = Image.new("RGB", (width, max(1, round((y1 - y0) * self.scale))), GRASS)
        self.draw = ImageDraw.Draw(self.image)

    def point(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.x0) * self.scale, (self.y1 - y) * self.scale)

    def rectangle(self, x0: float, y0: float, x1: float, y1: float, fill, outline=None) -> None:
        (a, b), (c, d) = self.point(x0, y1), self.point(x1, y0)
        self.draw.rectangle([a, b, c, d], fill=fill, outline=outline)

    def car(self, x: float, y: float, heading: float, length: float, width: float, colour, collided: bool) -> None:
        """A car whose front bumper midpoint is at (x, y), pointing along heading; a white wedge marks the front."""
        c, s = math.cos(heading), math.sin(heading)
        corners = [(0.0, -width / 2), (0.0, width / 2), (-length, width / 2), (-length, -width / 2)]
        polygon = [self.point(x + c * a - s * b, y + s * a + c * b) for a, b in corners]
        self.draw.polygon(polygon, fill=colour, outline=ALERT if collided else (0, 0, 0), width=3 if collided else 1)
        nose = [(0.0, 0.0), (-0.35 * length, width * 0.35), (-0.35 * length, -width * 0.35)]
        self.draw.polygon([self.point(x + c * a - s * b, y + s * a + c * b) for a, b in nose], fill=LINE)

    def text(self, x: float, y: float, words: str, fill=(0, 0, 0)) -> None:
        self.draw.text(self.point(x, y), words, fill=fill)


def _intersection(game, x: np.ndarray, collided: bool) -> Canvas:
    half = game.road_length / 2
    canvas = Canvas(-30.0, 20.0, -30.0, 20.0)
    road = game.car_width
    canvas.rectangle(-30, -road, 20, road, ROAD)
    canvas.rectangle(-road, -30, road, 20, ROAD)
    lower, upper = game.box_edges(1.0)
    edge = game.car_width / 2  # the square both cars must occupy at once to collide
    canvas.rectangle(lower - half, -edge, upper - half - game.car_length, edge, None, outline=ALERT if collided else LINE)
    canvas.car(x[0] - half, 0.0, 0.0, game.car_length, game.car_width, COLOURS[0], collided)
    canvas.car(0.0, x[2] - half, math.pi / 2, game.car_length, game.car_width, COLOURS[1], collided)
    canvas.text(x[0] - half - game.car_length, -2.0, f"{x[1]:.1f} m/s")
    canvas.text(2.0, x[2] - half, f"{x[3]:.1f} m/s")
    return canvas


def _road(x0: float, x1: float, y0: float, y1: float, lanes: tuple[float, ...]) -> Canvas:
    canvas = Canvas(x0, x1, y0 - 3.0, y1 + 3.0)
    canvas.rectangle(x0, y0, x1, y1, ROAD)
    for lane in lanes:
        for start in np.arange(math.floor(x0 / 4) * 4, x1, 4.0):
            canvas.rectangle(start, lane - 0.05, start + 2.0, lane + 0.05, LINE)
    return canvas


def _narrow_road(game, x: np.ndarray, collided: bool) -> Canvas:
    (px1, py1), (px2, py2) = game.global_positions(x)
    first = (px1, py1, x[2])
    second = (px2, py2, math.pi - x[6])  # the mirrored frame reverses player 2's heading
    centre = 0.5 * (first[0] + second[0])
    canvas = _road(centre - 20.0, centre + 20.0, 0.0, 6.0, (3.0,))
    for (px, py, heading), speed, colour in zip((first, second), (x[3], x[7]), COLOURS):
        canvas.car(px, py, heading, 3.0, 1.5, colour, collided)
        canvas.text(px - 1.5, py + 2.2 if py < 3.0 else py - 0.9, f"{speed:.1f} m/s")
    return canvas


def _lane_change(game, x: np.ndarray, collided: bool) -> Canvas:
    centre = 0.5 * (x[0] + x[4])
    canvas = _road(centre - 20.0, centre + 20.0, 0.0, 8.0, (4.0,))
    for player, colour in enumerate(COLOURS):
        px, py, heading, speed = x[4 * player : 4 * player + 4]
        canvas.car(px, py, heading, 3.0, 1.5, colour, collided)
        canvas.text(px - 3.0, py + 1.8 if py >= 4.0 else py - 0.9, f"{speed:.1f} m/s")
    return canvas


def _two_drones(game, x: np.ndarray, collided: bool) -> Canvas:
    canvas = Canvas(-2.0, 16.0, -2.0, 16.0)
    places = game.global_positions(x)
    positions = [(*places[0], x[3], x[4]), (*places[1], -x[9], -x[10])]  # mirrored frame: player 2's vx, vy flip
    for (px, py, pz, vx, vy), colour in zip(positions, COLOURS):
        radius = game.threshold / 2 * (1.0 + 0.5 * math.tanh(pz))  # higher drones look bigger
        (a, b), (c, d) = canvas.point(px - radius, py + radius), canvas.point(px + radius, py - radius)
        canvas.draw.ellipse([a, b, c, d], fill=colour, outline=ALERT if collided else (0, 0, 0),
                            width=3 if collided else 1)
        canvas.draw.line([canvas.point(px, py), canvas.point(px + 0.5 * vx, py + 0.5 * vy)], fill=(0, 0, 0), width=2)
        canvas.text(px + radius, py + radius, f"z={pz:+.2f}")
    return canvas


def _positions(game, x: np.ndarray, collided: bool) -> Canvas:
    """Any other game: each player's first two state coordinates as a dot, in the hull of the sampling boxes."""
    hull, half = domain_hull(game), len(game.player_state_names)
    low, high = np.asarray(hull.low), np.asarray(hull.high)
    x0, x1 = min(low[0], low[half]), max(high[0], high[half])
    y0, y1 = min(low[1], low[half + 1]), max(high[1], high[half + 1])
    pad = 0.1 * max(x1 - x0, y1 - y0, 1e-6)
    canvas = Canvas(x0 - pad, x1 + pad, y0 - pad, y1 + pad)
    for player, colour in enumerate(COLOURS):
        px, py = x[player * half], x[player * half + 1]
        (a, b), (c, d) = canvas.point(px - pad / 4, py + pad / 4), canvas.point(px + pad / 4, py - pad / 4)
        canvas.draw.ellipse([a, b, c, d], fill=colour, outline=ALERT if collided else (0, 0, 0))
    return canvas


#: Game class -> scene(game, joint state (n,), collided) -> Canvas; other games are drawn by their positions.
SCENES: dict[type, Callable] = {Intersection: _intersection, NarrowRoad: _narrow_road, LaneChange: _lane_change,
                                TwoDrones: _two_drones}


def register_scene(game_class: type, scene: Callable) -> None:
    """Draw states of ``game_class`` with ``scene(game, state (n,), collided) -> Canvas``."""
    SCENES[game_class] = scene


def render_frame(game: Game, state: np.ndarray, time: float | None = None, collision: bool = False) -> np.ndarray:
    """H x W x 3 uint8 top-down picture of joint state ``(n,)``; a red frame and label mark a collision."""
    state = np.asarray(state, dtype=np.float64)
    if not np.isfinite(state).all():
        canvas = Canvas(0.0, 1.0, 0.0, 1.0)
        canvas.text(0.05, 0.5, "no state (call reset)")
        return np.asarray(canvas.image, dtype=np.uint8)
    canvas = SCENES.get(type(game), _positions)(game, state, collision)
    width, height = canvas.image.size
    if collision:
        canvas.draw.rectangle([0, 0, width - 1, height - 1], outline=ALERT, width=6)
        canvas.draw.text((8, height - 18), "COLLISION", fill=ALERT)
    if time is not None:
        canvas.draw.text((8, 6), f"{game.name}  t = {time:.2f} s", fill=(0, 0, 0))
    for index, colour in enumerate(COLOURS):  # legend: which colour is which player
        top = 6 + 14 * index
        canvas.draw.rectangle([width - 78, top + 1, width - 68, top + 11], fill=colour, outline=(0, 0, 0))
        canvas.draw.text((width - 62, top), f"player_{index}", fill=(0, 0, 0))
    return np.asarray(canvas.image, dtype=np.uint8)


def save_gif(frames: list[np.ndarray], path, fps: float = 25.0) -> None:
    """Write uint8 frames (H, W, 3) as an animated GIF."""
    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)


#: SDL video drivers that draw nowhere a person can see.
HEADLESS_DRIVERS = ("offscreen", "dummy")


def _interactive_matplotlib() -> bool:
    """Whether matplotlib's current backend can show a window."""
    import matplotlib
    from matplotlib.backends import BackendFilter, backend_registry

    return matplotlib.get_backend().lower() not in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)


class HumanViewer:
    """Shows frames in a window: pygame if it is installed and a display opens, else matplotlib; with neither able
    to show a window (no display), it warns once and shows nothing."""

    def __init__(self, title: str = "hjgames", fps: float = 50.0) -> None:
        self.title, self.fps = title, fps
        self._pygame = self._screen = self._clock = self._figure = self._axes_image = None
        try:
            import pygame

            pygame.display.init()
            if pygame.display.get_driver() in HEADLESS_DRIVERS:
                pygame.display.quit()
            else:
                self._pygame = pygame
        except Exception:  # no pygame or no display: fall back to matplotlib
            self._pygame = None
        self.headless = self._pygame is None and not _interactive_matplotlib()
        if self.headless:
            warnings.warn("render_mode='human' has no display to show frames in (pygame opened no window and "
                          "matplotlib's backend is non-interactive), so nothing is shown: use render_mode='rgb_array' "
                          "and save the frames (hjgames_env.rendering.save_gif), or run where a display is set",
                          UserWarning, stacklevel=3)

    def show(self, frame: np.ndarray) -> None:
        """Display one H x W x 3 uint8 frame, paced at ``fps`` (nothing when :attr:`headless`)."""
        if self.headless:
            return
        if self._pygame is not None:
            pygame = self._pygame
            if self._screen is None:
                self._screen = pygame.display.set_mode(frame.shape[1::-1])
                pygame.display.set_caption(self.title)
                self._clock = pygame.time.Clock()
            pygame.event.pump()
            self._screen.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
            pygame.display.flip()
            self._clock.tick(self.fps)
            return
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure = plt.figure(self.title)
            self._axes_image = self._figure.add_subplot().imshow(frame)
            self._figure.axes[0].set_axis_off()
        else:
            self._axes_image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._pygame is not None:
            self._pygame.display.quit()
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = self._screen = None
