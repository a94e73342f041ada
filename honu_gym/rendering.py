"""Drawing of link chains (pendulums, manipulator) with pygame, headless or in a window."""

from __future__ import annotations

from typing import Any

import numpy as np

SIZE = 400


def _pygame():
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("rendering needs pygame: pip install 'honu-gym[render]'") from exc
    return pygame


def draw_chain(
    angles: np.ndarray,
    lengths: np.ndarray,
    target: np.ndarray | None = None,
    reach: float | None = None,
) -> np.ndarray:
    """Draw a planar chain of links hanging from a pivot; return an RGB image.

    Link i points at absolute angle ``angles[i]`` from straight down (theta = 0 hangs
    down), so its end is ``p_i = p_{i-1} + l_i [sin a_i, -cos a_i]``.

    Parameters
    ----------
    angles : ndarray, shape (n,)
        Absolute link angles (rad), counterclockwise from straight down.
    lengths : ndarray, shape (n,)
        Link lengths (m).
    target : ndarray, shape (n,), optional
        Absolute angles of a target pose, drawn as a thin grey chain.
    reach : float, optional
        Half-width of the drawn world (m); defaults to 1.2 times the total length.

    Returns
    -------
    ndarray, shape (SIZE, SIZE, 3), uint8
    """
    pygame = _pygame()
    reach = 1.2 * float(np.sum(lengths)) if reach is None else reach
    scale = SIZE / (2.0 * reach)
    surf = pygame.Surface((SIZE, SIZE))
    surf.fill((255, 255, 255))

    def points(a: np.ndarray) -> list[tuple[int, int]]:
        xy = np.cumsum(np.stack([lengths * np.sin(a), -lengths * np.cos(a)], axis=1), axis=0)
        xy = np.vstack([[0.0, 0.0], xy])
        # screen y grows downwards
        return [(int(SIZE / 2 + scale * px), int(SIZE / 2 - scale * py)) for px, py in xy]

    if target is not None:
        pygame.draw.lines(surf, (190, 190, 190), False, points(np.asarray(target)), 3)
    pts = points(np.asarray(angles, dtype=float))
    pygame.draw.lines(surf, (204, 77, 77), False, pts, 8)
    for p in pts[:-1]:
        pygame.draw.circle(surf, (40, 40, 40), p, 6)
    pygame.draw.circle(surf, (77, 77, 204), pts[-1], 7)
    return np.transpose(np.array(pygame.surfarray.pixels3d(surf)), axes=(1, 0, 2)).copy()


def show_frame(window: Any, frame: np.ndarray, fps: int) -> Any:
    """Blit ``frame`` into a pygame window (created on first use); return the window."""
    pygame = _pygame()
    if window is None:
        pygame.init()
        pygame.display.init()
        window = pygame.display.set_mode(frame.shape[1::-1])
    surf = pygame.surfarray.make_surface(np.transpose(frame, axes=(1, 0, 2)))
    window.blit(surf, (0, 0))
    pygame.event.pump()
    pygame.display.flip()
    pygame.time.Clock().tick(fps)
    return window


def close_window() -> None:
    """Close the pygame display."""
    pygame = _pygame()
    pygame.display.quit()
    pygame.quit()
