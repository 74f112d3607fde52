"""HDF5 results files (schema: docs/hdf5.md). The only package that imports h5py."""

from .hdf5 import Layout as Layout
from .hdf5 import Results as Results
from .hdf5 import ResultsFileError as ResultsFileError
from .hdf5 import SweepWriter as SweepWriter
from .hdf5 import make_layout as make_layout
from .hdf5 import read_attr as read_attr
from .lock import WriterLock as WriterLock
from .lock import probe_writer as probe_writer
from .provenance import provenance as provenance
