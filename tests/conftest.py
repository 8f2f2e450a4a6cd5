import os

os.environ.setdefault("MPLBACKEND", "Agg")
# the live pygame window (render_mode="human", pursuit-play) is drawn in memory: no display, no Xvfb
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
