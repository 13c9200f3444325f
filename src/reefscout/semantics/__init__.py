"""Unsupervised online semantic mapping: visual words, cells, a spatiotemporal topic model."""

from .metrics import ami
from .model import FrameReport, TopicModel, TopicModelConfig, default_extractor
from .vocabulary import BinaryVocabulary, build_vocabulary, default_vocabulary
from .words import WordExtractor, Words

__all__ = [
           "BinaryVocabulary",
           "FrameReport",
           "TopicModel",
           "TopicModelConfig",
           "WordExtractor",
           "Words",
           "ami",
           "build_vocabulary",
           "default_extractor",
           "default_vocabulary",
]
