"""Dataset export: demonstration bags -> npz / robomimic HDF5, plots and open-loop replay.

ROS-free: rosbags, numpy, scipy (and h5py, matplotlib, tqdm for the writers and tools). Works
on a machine without ROS (``pip install rosbags numpy scipy h5py matplotlib tqdm`` then
``pip install src/teleimpedance``).
"""
