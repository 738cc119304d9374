from engine.priors.tv import tv_denoise_per_frame

__all__ = ["tv_denoise_per_frame"]
