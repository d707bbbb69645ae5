"""The files an animation's frames go into: GIF (:mod:`.gif`, its palette :mod:`.gif_palette`), MP4
(:mod:`.mp4`, through ffmpeg: :mod:`.ffmpeg`) and the sink that encodes one frame while the next is drawn
(:mod:`.sink`). The frames themselves are :mod:`amateur_drawings.animate.render`'s."""
