"""Many MoMo transfers, batched, as four stages with one typed value between each:

    jobs (jobs.py, manifest.py)
      -> resolve (resolve.py): every distinct member read, drawn or inverted once  -> Members
      -> plan (plan.py): batches that fit one network pass, laid out as rows        -> PlannedBatch
      -> sample (sample.py): the batch denoised, outputs mixing attention           -> features [M + O, T, 263]
      -> write (write.py): outputs finished and written, each with its TransferRecord (record.py) last

The settings (settings.py) are validated when made: the method, the files, reading, caching, batch size. Before
any work, outputs.py checks where the outputs go (no input overwritten, no file replaced that no transfer wrote).
`run.py` chains the stages. This file imports nothing, so that settings and jobs load without torch.
"""
