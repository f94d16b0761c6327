"""The post-processor (report sections 1 and 6): extra steps, then the vertical flip.

"we pass the image off to "postprocessor.m", which converts from our coordinate
system to Matlab's ... After a simple vertical flip"; "We can use it to
implement any function that we perform on post-rendering, such as blur,
linear/quadratic bloom, and so forth."
"""

from __future__ import annotations

import numpy as np

from .scene import Bloom, Blur


def box_blur(image: np.ndarray, axis: int, radius: int) -> np.ndarray:
    """Mean over ``2 * radius + 1`` pixels along ``axis``, edges repeated.

    Report section 6: "a simple vertical 1-pixel blur" is ``axis = 0`` (X,
    the image's vertical), ``radius = 1``.
    """
    if radius == 0:
        return image
    pad = [(0, 0)] * image.ndim
    pad[axis] = (radius, radius)
    padded = np.pad(image, pad, mode="edge")
    size = image.shape[axis]
    total = sum(np.take(padded, np.arange(k, k + size), axis=axis) for k in range(2 * radius + 1))
    return total / image.dtype.type(2 * radius + 1)


def bloom(image: np.ndarray, step: Bloom) -> np.ndarray:
    """"linear/quadratic bloom": the excess over the threshold (squared for
    quadratic), box-blurred in both axes, times ``strength``, added back."""
    excess = np.maximum(image - image.dtype.type(step.threshold), 0)
    if step.falloff == "quadratic":
        excess = excess * excess
    glow = box_blur(box_blur(excess, 0, step.radius), 1, step.radius)
    return image + image.dtype.type(step.strength) * glow


def apply_steps(image: np.ndarray, steps) -> np.ndarray:
    """The scene's ``post`` steps in order, on the ``(N, M, 3)`` image in render orientation."""
    for step in steps:
        if isinstance(step, Blur):
            image = box_blur(image, 0 if step.axis == "x" else 1, step.radius)
        else:
            image = bloom(image, step)
    return image


def flip(array: np.ndarray) -> np.ndarray:
    """Render orientation to output orientation.

    "our X axis points up for positive numbers, and down for negative, while
    Matlab's i axis points up for negative numbers and down for positive
    numbers. After a simple vertical flip": the largest X goes to the top row.

    >>> flip(np.array([[1], [2], [3]])).ravel().tolist()
    [3, 2, 1]
    """
    return array[::-1]
