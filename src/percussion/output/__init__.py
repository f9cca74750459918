"""Result files (stage 6 of the data flow): VTU fields for ParaView, PNG pictures, text.

Every file is written atomically (temporary file in the same folder, then ``os.replace``),
so a reader never sees a half-written result.
"""
